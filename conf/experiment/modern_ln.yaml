# @package _global_
# The modern preset with LayerNorm after every hidden Linear of the actor and the critic. On
# cartpole_swingup from states it learns much faster than `modern` (median eval return 777 against 619 at
# 50k steps) but ends a little lower at 100k (839 against 846); see benchmarks/README.md.
defaults:
  - modern
  - _self_
compile: auto   # unlike modern's, its LayerNorm update runs faster compiled (benchmarks/README.md#compiling-the-update)
network:
  layer_norm: true
