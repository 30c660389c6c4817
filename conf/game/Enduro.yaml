name: Enduro
n_actions: 9
