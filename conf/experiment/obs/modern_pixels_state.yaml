# @package _global_
# experiment=modern with obs=pixels_state: as from pixels alone.
defaults:
  - modern_pixels
