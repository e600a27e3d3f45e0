# @package _global_
# The paper's Figure 2 ablation: TD targets from the online actor and critic (no target networks).
loss:
  delay_actor: false
  delay_value: false
target_update: null
