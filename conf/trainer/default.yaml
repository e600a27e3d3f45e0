_target_: ddpg_trl.trainer.DDPGTrainer
_partial_: true
total_frames: ${total_frames}
init_random_frames: ${init_random_frames}
eval_every: ${eval_every}
eval_episodes: ${eval_episodes}
checkpoint_every: ${checkpoint_every}
utd_ratio: 1.0            # gradient steps per collected frame (paper: one per environment step)
final_lr_scale: ${oc.select:optim.final_lr_scale,1.0}  # an optim group of your own may leave it out
log_every: 1000           # frames between logged loss averages and frames/s
progress: ${progress}
gamma: ${loss.gamma}           # discount of the observed returns the critic's estimates are compared with
video_every: 0             # record a test episode every N evaluations to run_dir/videos (0: never)
video_size: 128            # dm_control video frames are video_size x video_size
device: ${device}           # networks and sampled batches
reward_range: ${reward_range}  # the critic's mean Q is checked against reward_range / (1 - gamma); null: never
q_range_tolerance: 0.05    # slack of that check, as a fraction of the range's width
update_order: sequential  # critic step, then the actor's loss through the updated critic (paper); joint: one pass, both through the critic before its step
