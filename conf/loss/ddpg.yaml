# TorchRL DDPGLoss with target actor and critic; TD(0) targets.
_target_: ddpg_trl.loss.make_ddpg_loss
_partial_: true
gamma: 0.99
delay_actor: true
delay_value: true
loss_function: l2
reward_bounds: null       # [low, high] of every reward: clamp TD targets to [low, high] / (1 - gamma)
target_statistics: batch     # batch norm in the target pass: batch (statistics of the s' batch) or running (the targets' own)
