# @package _global_
# The modern preset with LayerNorm after every hidden Linear of the actor and the critic: each sample's
# features are rescaled, which keeps the critic's targets from running away between updates. The better
# of the presets on cartpole_swingup from states (benchmarks/README.md).
defaults:
  - modern
  - _self_
preset: modern_ln
network:
  layer_norm: true
