# @package _global_
task_name: ball_in_cup_catch
env:
  domain: ball_in_cup
  task: catch
total_frames: 500_000
pixels:
  action_repeat: 4   # PlaNet/CURL/DrQ's value (experiment=modern_pixels)
