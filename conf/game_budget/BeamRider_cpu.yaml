# @package _global_
# BeamRider on a 2-core CPU (budget=cpu). Sized from the paper's Table I: about 680 stacks per
# trajectory. Training, at about 12 ms per training stack and epoch for the Combined VAE + CNN
# lane (one thread; first measured on Pong in bf16 with AMX, and it holds in fp32 on AVX2, see
# conf/budget/cpu.yaml), is held to about 60 min: train stacks x epochs
# <= 290k. Evaluation, at about 200 steps/s, to about 10 min: episodes x 680 <= 60k per condition.
# Trajectories cut from 300 to 24 (about 13k train stacks, estimated); epochs stay 20.
# Measured with the shipped 2M-step player: 24 trajectories held 23,854 stacks (994 per trajectory,
# over the estimate of 680; generated in 39 s), about 19k train stacks x 20 epochs, 30% over the
# 290k budget. So trajectories are cut again, to 18 (about 14k train stacks x 20 epochs), and the
# episodes to 60 per condition (60 x 994 <= 60k).
data:
  protocol:
    trajectories: 18     # paper 300; a multiple of 6 keeps the 4:1:1 start mix
epochs: 20               # paper 20
eval:
  interpolatory:
    episodes: 60       # paper 300; a multiple of 6 keeps the 4:1:1 start mix
  extrapolatory:
    episodes: 60       # paper 300
