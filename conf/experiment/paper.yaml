# @package _global_
# The paper's hyperparameters: these are the component defaults, so from states this preset changes
# nothing; from pixels it takes the paper's pixel minibatch (conf/experiment/obs/paper_pixels.yaml).
defaults:
  - _self_
  - optional /experiment/obs@_global_: paper_${obs}   # what the paper changes for pixel observations
