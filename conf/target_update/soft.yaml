# theta' <- tau * theta + (1 - tau) * theta' after every gradient step, for weights and batch-norm
# statistics (TorchRL's SoftUpdate, extended to buffers: see ddpg_trl/target_update.py).
_target_: ddpg_trl.target_update.SoftUpdateWithStatistics
_partial_: true
tau: 0.001
