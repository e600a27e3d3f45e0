# @package _global_
# The paper's pixel setting: obs=pixels carries its values (64x64 RGB, action repeat 3 with the renderings
# of one repeated action stacked, three 32-filter conv layers, 200-200, output init 3e-4, batch 16), with
# the paper's optimisers, OU noise, tau and batch norm from the component defaults.
defaults:
  - override /obs: pixels
preset: paper_pixels
