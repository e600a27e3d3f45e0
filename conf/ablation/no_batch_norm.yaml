# @package _global_
# The paper's Figure 2 ablation: no batch normalization in either network.
network:
  batch_norm: false
