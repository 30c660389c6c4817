# @package _global_
# SpaceInvaders on a 2-core CPU (budget=cpu). Sized from the paper's Table I: about 390 stacks per
# trajectory. Training, at about 12 ms per training stack and epoch for the Combined VAE + CNN
# lane (one thread; first measured on Pong in bf16 with AMX, and it holds in fp32 on AVX2, see
# conf/budget/cpu.yaml), is held to about 60 min: train stacks x epochs
# <= 290k. Evaluation, at about 200 steps/s, to about 10 min: episodes x 390 <= 60k per condition.
# Trajectories cut from 300 to 48 (about 15k train stacks); epochs stay 20. Measured with the
# shipped 2M-step player: 48 trajectories hold 16,962 stacks (353 per trajectory).
data:
  protocol:
    trajectories: 48     # paper 300; a multiple of 6 keeps the 4:1:1 start mix
epochs: 20               # paper 20
eval:
  interpolatory:
    episodes: 150       # paper 300; a multiple of 6 keeps the 4:1:1 start mix
  extrapolatory:
    episodes: 150       # paper 300
