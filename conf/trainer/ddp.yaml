# Several GPUs or nodes (Lightning's DDP; SLURM is detected by Lightning itself).
# On CPU: trainer=ddp trainer.accelerator=cpu trainer.devices=2 (gloo).
defaults: [default]
strategy: ddp
accelerator: auto
devices: auto
num_nodes: 1
sync_batchnorm: false
