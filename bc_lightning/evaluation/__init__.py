"""Algorithm 1: imitation accuracy measured by playing."""
