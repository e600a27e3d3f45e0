# @package _global_
# DDPG from pixels: a rendering env, conv networks and a frame buffer. As in the paper by default: 64x64 RGB,
# action repeat 3, and a 9-channel observation made of the renderings after each of the 3 simulator steps of
# one repeated action. Each experiment's pixel values are in conf/experiment/obs/EXPERIMENT_pixels.yaml.
defaults:
  - override /env: dmcontrol_pixels
  - override /network: conv
  - override /buffer: frames
trainer:
  sample_ahead: 1  # one draw per update: a pixel batch's copying dwarfs a draw's overhead, and 10 together ran 21% slower
