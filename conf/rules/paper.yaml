# The environment's rules under the paper's protocol (SPEC section 1), written once: the dataset's
# protocol (data.protocol) and every Algorithm-1 condition (eval.<name>) take them from here, so
# `rules.sticky_p=0` changes all of them; `data.protocol.sticky_p=...` or `eval.extrapolatory.sticky_p=...`
# still changes one. Checked by bc_lightning.env_rules.EnvRules.
sticky_p: 0.25               # the previous taken action is repeated with this probability
terminal_on_life_loss: true  # an episode ends at the first life lost
max_steps: 27000             # cap on recorded agent steps per episode
