# @package _global_
# The paper's sizes (SPEC sections 1-5): nothing is changed. budget=cpu sizes each game for a 2-core CPU.
