# @package _global_
task_name: pendulum_swingup
env:
  domain: pendulum
  task: swingup
total_frames: 500_000
