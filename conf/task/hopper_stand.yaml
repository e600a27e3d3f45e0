# @package _global_
task_name: hopper_stand
env:
  domain: hopper
  task: stand
total_frames: 1_000_000
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  default: mppi      # contact-rich: getting up from the ground
  mppi:
    horizon: 80      # 1.6 s: getting up from the random start takes a second or more
    samples: 64      # 4 simulator steps per control step: an episode takes minutes instead of half an hour
    noise_std: 0.6
