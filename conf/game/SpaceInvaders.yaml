name: SpaceInvaders
n_actions: 6
