# Datasets and downloaded players are cached here and shared by all runs.
cache_dir: ~/.cache/bc_lightning
# Each command writes into its own Hydra run folder.
output_dir: ${hydra:runtime.output_dir}
