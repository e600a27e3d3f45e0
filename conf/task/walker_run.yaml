# @package _global_
task_name: walker_run
env:
  domain: walker
  task: run
total_frames: 1_000_000
pixels:
  action_repeat: 2   # PlaNet/CURL/DrQ's value (experiment=modern obs=pixels)
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  default: mppi
  mppi:
    horizon: 40      # 1 s: 10 simulator steps per control step make each planned step costly
    samples: 64      # with horizon 40, ~3.5 min per episode on one core (256 x 80: over an hour)
