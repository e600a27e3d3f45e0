# @package _global_
task_name: hopper_hop
env:
  domain: hopper
  task: hop
total_frames: 1_000_000
