# @package _global_
# The paper's Figure 2 ablation: no batch normalization in either network.
ablation: no_batch_norm
network:
  batch_norm: false
