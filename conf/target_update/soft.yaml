# theta' <- tau * theta + (1 - tau) * theta' after every gradient step.
_target_: torchrl.objectives.SoftUpdate
_partial_: true
tau: 0.001
