name: Pong
n_actions: 6
