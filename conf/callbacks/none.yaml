# No callbacks at all (for a bare fast_dev_run).
