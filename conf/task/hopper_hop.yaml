# @package _global_
task_name: hopper_hop
env:
  domain: hopper
  task: hop
total_frames: 1_000_000
task_planner:        # python -m ddpg_trl.baselines.planner: this task's planner and settings (docs/baselines.md)
  default: mppi      # the cost reads a sensor (the torso subtree's speed)
  mppi:
    horizon: 80      # 1.6 s: getting up from the random start takes a second or more
    samples: 64      # 4 simulator steps per control step: an episode takes minutes instead of half an hour
    noise_std: 0.6
