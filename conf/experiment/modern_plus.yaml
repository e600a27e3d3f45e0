# @package _global_
# modern_ln plus two changes that hold its late runs steady: TD targets clamped to what the task's rewards
# can add up to (loss.reward_bounds: the task's reward_range per agent step; no clamp where a task has none), and
# learning rates that fall linearly to zero by total_frames. The best preset on cartpole_swingup from
# states: median eval return 862 at 100k steps over seeds 0-4, 850 over seeds 0-9 (benchmarks/README.md).
defaults:
  - modern_ln
  - _self_
loss:
  reward_bounds: ${step_reward_range}
optim:
  final_lr_scale: 0.0
