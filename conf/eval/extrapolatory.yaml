# Algorithm 1 outside the training conditions: 300 episodes after 150 random actions.
name: extrapolatory
episodes: 300
conditions: [[150, 1]]
seed: 2000002
sticky_p: ${rules.sticky_p}          # the rules: conf/rules/paper.yaml
terminal_on_life_loss: ${rules.terminal_on_life_loss}
max_steps: ${rules.max_steps}
