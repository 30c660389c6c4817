name: BeamRider
n_actions: 9
