_target_: torchrl.record.loggers.csv.CSVLogger
exp_name: logs
log_dir: ${run_dir}
