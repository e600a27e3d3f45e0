# @package _global_
task_name: reacher_easy
env:
  domain: reacher
  task: easy
total_frames: 500_000
pixels:
  action_repeat: 4   # PlaNet/CURL/DrQ's value (experiment=modern obs=pixels)
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  ilqg:
    horizon: 30
