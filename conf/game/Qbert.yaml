name: Qbert
n_actions: 6
