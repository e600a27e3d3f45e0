# Receding-horizon iLQG (python -m ddpg_trl.baselines.planner); a task file's task_planner.ilqg overrides these.
_target_: ddpg_trl.baselines.planner.ILQGPlanner
horizon: 50             # control steps planned ahead
iterations: 3           # backward passes per executed step, warm-started from the last plan
first_iterations: 30    # backward passes for an episode's first plan, from zero controls
regularization: 0.0     # initial Levenberg-Marquardt term (grown when a pass fails)
