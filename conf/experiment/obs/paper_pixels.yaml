# @package _global_
# experiment=paper with obs=pixels: the paper's minibatch of 16 from pixels (64 from states). Its pixel
# networks (three 32-filter conv layers, 200-200, output init 3e-4) are network=conv's defaults.
buffer:
  batch_size: 16
