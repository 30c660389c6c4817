name: Seaquest
n_actions: 18
