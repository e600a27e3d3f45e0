# @package _global_
task_name: finger_spin
env:
  domain: finger
  task: spin
total_frames: 1_000_000
pixels:
  action_repeat: 2   # PlaNet/CURL/DrQ's value (experiment=modern obs=pixels)
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  default: mppi
  mppi:
    horizon: 30      # 0.6 s, a flick and the spin after it; 50 scored lower
    samples: 64
    noise_std: 0.8   # a flick needs controls far from the last plan's: 0.3 scored 191, 0.8 scored 577-676
