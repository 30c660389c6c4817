# @package _global_
# Enduro on a 2-core CPU (budget=cpu). Sized from the paper's Table I: about 3400 stacks per
# trajectory. Training, at about 12 ms per training stack and epoch for the Combined VAE + CNN
# lane (one thread; first measured on Pong in bf16 with AMX, and it holds in fp32 on AVX2, see
# conf/budget/cpu.yaml), is held to about 60 min: train stacks x epochs
# <= 290k. Evaluation, at about 200 steps/s, to about 10 min: episodes x 3400 <= 60k per condition.
# Even 18 trajectories (the smallest that keeps the mix and a stratified split) hold about 49k train stacks, so epochs are cut to 6.
# Measured with the shipped 2M-step player: 18 trajectories hold 59,281 stacks (3,293 per
# trajectory), so the sizes stand.
data:
  protocol:
    trajectories: 18     # paper 300; a multiple of 6 keeps the 4:1:1 start mix
epochs: 6               # paper 20
eval:
  interpolatory:
    episodes: 18       # paper 300; a multiple of 6 keeps the 4:1:1 start mix
  extrapolatory:
    episodes: 18       # paper 300
