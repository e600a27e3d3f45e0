# TD3 (Fujimoto et al., 2018) from TorchRL's TD3Loss: twin critics regressed on the smaller target estimate,
# clipped Gaussian noise on the target action, and the actor and targets stepping once every actor_delay
# critic steps. Composes with every preset (loss=td3); experiment=td3 also takes TD3's own hyperparameters.
_target_: ddpg_trl.loss.make_td3_loss
_partial_: true
gamma: 0.99
policy_noise: 0.2         # std of the target action's noise (in action units: the actions lie in [-1, 1])
noise_clip: 0.5           # that noise is clipped to [-noise_clip, noise_clip]
actor_delay: 2            # critic steps per actor and target step
num_qvalue_nets: 2        # critics whose minimum is the target
loss_function: l2
delay_actor: true         # target copy of the actor
delay_value: true         # target copies of the critics
reward_bounds: null       # [low, high] of every reward: clamp TD targets to [low, high] / (1 - gamma)
