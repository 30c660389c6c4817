name: MsPacman
n_actions: 9
