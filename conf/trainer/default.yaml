# The training loop (ddpg_trl/trainer.py): what it does when, in collected frames.
_target_: ddpg_trl.trainer.DDPGTrainer
_partial_: true
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
eval_every: ${eval_every}
checkpoint_every: ${checkpoint_every}
utd_ratio: 1.0            # gradient steps per collected frame (paper: one per environment step)
log_every: 1000           # frames between logged loss averages and frames/s
sample_ahead: 16           # minibatches drawn from the replay in one call (1: one per update)
policy_sync_every: ${oc.select:collector.policy_sync_every,0}  # the collector node's (0: never)
progress: ${progress}
device: ${device}           # sampled batches go here (the networks live there)
reward_range: ${step_reward_range}  # the critic's mean Q is checked against reward_range / (1 - gamma); null: never
q_range_tolerance: 0.05    # slack of that check, as a fraction of the range's width
gamma: ${loss.gamma}
