# @package _global_
task_name: hopper_stand
env:
  domain: hopper
  task: stand
total_frames: 1_000_000
