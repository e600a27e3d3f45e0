# MPPI over batched MuJoCo rollouts (python -m ddpg_trl.baselines.planner planner=mppi); a task file's
# task_planner.mppi overrides these.
_target_: ddpg_trl.baselines.planner.MPPIPlanner
horizon: 80             # control steps planned ahead
samples: 256            # noisy control sequences per iteration
noise_std: 0.3          # control noise, as a fraction of each control's half range
temperature: 0.1        # softmax temperature, as a fraction of the sampled costs' spread (median - min)
iterations: 1           # sampling rounds per executed step
seed: ${seed}
threads: ${ddpg_trl.job_threads:${threads}}     # rollout threads: the command's threads= (1 for the default, auto)
