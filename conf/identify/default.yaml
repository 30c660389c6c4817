# Who is playing? Identification settings (python -m bc_lightning.identify).
lengths: [1, 5, 10, 25, 50, 100]   # steps observed; the full trajectory is always added
calibrate: true                    # temperature-scale each clone on its own validation split
cross_imitation: true              # Algorithm-1 accuracy of clone k when player j drives (eval.interpolatory)
pooled_vae: false                  # also fit identify.pooled_model on all players' data pooled (latent space by player)
pooled_epochs: null                # its epochs (null: the clones' epochs); the pooled data is K times larger
n_envs: 16                         # lockstep envs for held-out play and cross-imitation
workers: 2                         # emulator processes (0: all in this process); same results either way
env_backend: ${data.env_backend}   # the data group's emulator backend (data.env_backend)
force: false                       # go on even if evaluation seeds overlap training seeds (warns loudly)
