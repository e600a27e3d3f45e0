# @package _global_
# The paper's Figure 2 ablation: neither target networks nor batch normalization.
defaults:
  - no_target_net
  - no_batch_norm
