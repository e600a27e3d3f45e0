# The paper's low-dimensional networks. Shapes and action bounds come from the env specs.
hidden_sizes: [400, 300]
batch_norm: true          # BN on the state input and hidden layers (actor), before the action (critic)
final_init: 3.0e-3        # output layers drawn uniformly in [-final_init, final_init]
critic_action_layer: 1    # state-only hidden layers before the action joins the critic (0: at the input)
layer_norm: false         # LayerNorm after every hidden Linear of both networks (needs batch_norm=false)
bn_momentum: 0.1          # weight of each batch in BN's running statistics, which acting uses (paper: not given)
actor_output_norm: false  # BN on the actor's output layer too, before the tanh (needs batch_norm)
bn_after_relu: false      # each hidden BN after its ReLU (on the next layer's input), not before (paper: not given)
actor:
  _target_: ddpg_trl.networks.make_actor
  _partial_: true
  hidden_sizes: ${..hidden_sizes}
  batch_norm: ${..batch_norm}
  final_init: ${..final_init}
  layer_norm: ${..layer_norm}
  bn_momentum: ${..bn_momentum}
  output_norm: ${..actor_output_norm}
  bn_after_relu: ${..bn_after_relu}
critic:
  _target_: ddpg_trl.networks.make_critic
  _partial_: true
  hidden_sizes: ${..hidden_sizes}
  batch_norm: ${..batch_norm}
  final_init: ${..final_init}
  action_layer: ${..critic_action_layer}
  layer_norm: ${..layer_norm}
  bn_momentum: ${..bn_momentum}
  bn_after_relu: ${..bn_after_relu}
