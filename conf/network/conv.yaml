# The paper's pixel networks: three conv layers of 32 filters (no pooling), then two fully connected
# layers of 200 units; output layers drawn in [-3e-4, 3e-4]. The paper gives no kernel sizes or strides.
hidden_sizes: [200, 200]
channels: [32, 32, 32]
kernel_size: 3
strides: [2, 2, 2]
batch_norm: true
layer_norm: false         # LayerNorm after every hidden Linear of the heads (needs batch_norm=false)
final_init: 3.0e-4
critic_action_layer: 1
shared_encoder: false     # true: one encoder, the critic's, trained by the critic only (SAC-AE, DrQ)
trunk_features: null      # null: the paper's; a number adds DrQ-v2's Linear-LayerNorm-tanh trunk
actor:
  _target_: ddpg_trl.networks.make_pixel_actor
  _partial_: true
  hidden_sizes: ${..hidden_sizes}
  channels: ${..channels}
  kernel_size: ${..kernel_size}
  strides: ${..strides}
  batch_norm: ${..batch_norm}
  final_init: ${..final_init}
  trunk_features: ${..trunk_features}
  layer_norm: ${..layer_norm}
critic:
  _target_: ddpg_trl.networks.make_pixel_critic
  _partial_: true
  hidden_sizes: ${..hidden_sizes}
  channels: ${..channels}
  kernel_size: ${..kernel_size}
  strides: ${..strides}
  batch_norm: ${..batch_norm}
  final_init: ${..final_init}
  trunk_features: ${..trunk_features}
  layer_norm: ${..layer_norm}
  action_layer: ${..critic_action_layer}
