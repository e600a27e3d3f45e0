# @package _global_
# Pixels and the low-dimensional features together (the paper's third setting): the features join the
# encoder's output before the fully connected layers.
defaults:
  - pixels
env:
  state: true
