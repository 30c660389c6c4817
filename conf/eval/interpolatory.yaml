# Algorithm 1 under the training conditions: 200 normal starts, 50 after 75, 50 after 100 random actions.
name: interpolatory
episodes: 300
conditions: [[0, 4], [75, 1], [100, 1]]
seed: 1000001          # episode seeds derive from (seed, index); checked disjoint from the data's
sticky_p: ${rules.sticky_p}          # the rules: conf/rules/paper.yaml
terminal_on_life_loss: ${rules.terminal_on_life_loss}
max_steps: ${rules.max_steps}
