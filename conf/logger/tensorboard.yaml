_target_: torchrl.record.loggers.tensorboard.TensorboardLogger
exp_name: ${run_dir}/tensorboard
