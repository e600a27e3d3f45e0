# @package _global_
task_name: reacher_hard
env:
  domain: reacher
  task: hard
total_frames: 1_000_000
