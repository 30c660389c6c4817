_target_: lightning.pytorch.Trainer
default_root_dir: ${paths.output_dir}
max_epochs: ${epochs}
accelerator: auto
devices: 1
precision: 32-true
deterministic: warn        # same seed -> same metrics on CPU
log_every_n_steps: 50
num_sanity_val_steps: 0
use_distributed_sampler: false   # the DataModule shards by itself (DDP-safe, no full loads)
