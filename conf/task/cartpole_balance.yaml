# @package _global_
task_name: cartpole_balance
env:
  domain: cartpole
  task: balance
total_frames: 500_000
