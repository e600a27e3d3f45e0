# @package _global_
# experiment=paper with obs=pixels_state: as from pixels alone.
defaults:
  - paper_pixels
