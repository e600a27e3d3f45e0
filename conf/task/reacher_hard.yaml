# @package _global_
task_name: reacher_hard
env:
  domain: reacher
  task: hard
total_frames: 1_000_000
pixels:
  action_repeat: 4   # PlaNet/CURL/DrQ's value (experiment=modern obs=pixels)
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  ilqg:
    horizon: 30
