# @package _global_
# DDPG from pixels, as in the paper: 64x64 RGB, action repeat 3, and a 9-channel observation made of the
# renderings after each of the 3 simulator steps of one repeated action; conv networks, minibatch 16.
defaults:
  - override /env: dmcontrol_pixels
  - override /network: conv
  - override /buffer: frames
obs: pixels
buffer:
  batch_size: 16
trainer:
  sample_ahead: 1  # one draw per update: a pixel batch's copying dwarfs a draw's overhead, and 10 together ran 21% slower
