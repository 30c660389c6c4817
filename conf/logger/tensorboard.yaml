# TensorBoard under <run folder>/tensorboard/<run_name>: `tensorboard --logdir <run folder>/tensorboard`
# lists the run by that name. Lightning's epoch scalar and the learning rate go under trainer/.
_target_: bc_lightning.tensorboard_logger.RunTensorBoardLogger
save_dir: ${paths.output_dir}
run_name: null     # null: <Game>_<model><run_tag>, e.g. Breakout_combined, Breakout_combined_quick
