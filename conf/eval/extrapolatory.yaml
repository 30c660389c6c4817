# Algorithm 1 outside the training conditions: 300 episodes after 150 random actions.
name: extrapolatory
episodes: 300
conditions: [[150, 1]]
seed: 2000002
sticky_p: 0.25
terminal_on_life_loss: true
max_steps: 27000
