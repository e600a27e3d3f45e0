# Offline unless WANDB_API_KEY is set or WANDB_MODE=online; sync later with `wandb sync`.
_target_: torchrl.record.loggers.wandb.WandbLogger
exp_name: ${task_name}_seed${seed}
offline: ${ddpg_trl.wandb_offline:}
save_dir: ${run_dir}
project: ddpg_trl
