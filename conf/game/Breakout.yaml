name: Breakout
n_actions: 4
