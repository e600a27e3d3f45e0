# @package _global_
task_name: ball_in_cup_catch
env:
  domain: ball_in_cup
  task: catch
total_frames: 500_000
pixels:
  action_repeat: 4   # PlaNet/CURL/DrQ's value (experiment=modern obs=pixels)
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  default: mppi
  mppi:
    horizon: 40      # 0.8 s: enough to swing the ball over the rim
    samples: 32      # a 4-dof model: few samples suffice, and an episode takes minutes instead of ten
