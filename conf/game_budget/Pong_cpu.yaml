# @package _global_
# Pong on a 2-core CPU (budget=cpu). Sized from the paper's Table I: about 2440 stacks per
# trajectory. Training, at about 12 ms per training stack and epoch for the Combined VAE + CNN
# lane (one thread; first measured on Pong in bf16 with AMX, and it holds in fp32 on AVX2, see
# conf/budget/cpu.yaml), is held to about 60 min: train stacks x epochs
# <= 290k. Evaluation, at about 200 steps/s, to about 10 min: episodes x 2440 <= 60k per condition.
# As the committed Pong row was run (results/run_pong.sh): 18 trajectories (34k train stacks), 10 epochs, 12 episodes per condition; about 71 min of training.
data:
  protocol:
    trajectories: 18     # paper 300; a multiple of 6 keeps the 4:1:1 start mix
epochs: 10               # paper 20
eval:
  interpolatory:
    episodes: 12       # paper 300; a multiple of 6 keeps the 4:1:1 start mix
  extrapolatory:
    episodes: 12       # paper 300
