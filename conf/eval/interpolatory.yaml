# Algorithm 1 under the training conditions: 200 normal starts, 50 after 75, 50 after 100 random actions.
name: interpolatory
episodes: 300
conditions: [[0, 4], [75, 1], [100, 1]]
seed: 1000001          # episode seeds derive from (seed, index); checked disjoint from the data's
sticky_p: 0.25
terminal_on_life_loss: true
max_steps: 27000
