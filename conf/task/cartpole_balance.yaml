# @package _global_
task_name: cartpole_balance
env:
  domain: cartpole
  task: balance
total_frames: 500_000
pixels:
  action_repeat: 8   # PlaNet/CURL/DrQ's value (experiment=modern obs=pixels)
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  default: mppi
