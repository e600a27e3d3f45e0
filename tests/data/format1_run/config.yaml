task_name: cartpole_swingup
reward_range:
- 0.0
- 1.0
preset: paper
ablation: none
obs: state
seed: 0
total_frames: 400
init_random_frames: 100
n_steps: 1
eval_every: 200
eval_episodes: 1
checkpoint_every: 200
device: cpu
threads: 1
progress: false
run_dir: /tmp/format1_run
resume: null
env:
  _target_: ddpg_trl.envs.make_dmcontrol_env
  _partial_: true
  domain: cartpole
  task: swingup
  max_episode_steps: null
  frame_skip: 1
  device: cpu
network:
  hidden_sizes:
  - 16
  - 16
  batch_norm: true
  final_init: 0.003
  critic_action_layer: 1
  layer_norm: false
  actor:
    _target_: ddpg_trl.networks.make_actor
    _partial_: true
    hidden_sizes:
    - 16
    - 16
    batch_norm: true
    final_init: 0.003
    layer_norm: false
  critic:
    _target_: ddpg_trl.networks.make_critic
    _partial_: true
    hidden_sizes:
    - 16
    - 16
    batch_norm: true
    final_init: 0.003
    action_layer: 1
    layer_norm: false
exploration:
  _target_: torchrl.modules.OrnsteinUhlenbeckProcessModule
  _partial_: true
  theta: 0.15
  sigma: 0.2
  mu: 0.0
  dt: 1.0
  eps_init: 1.0
  eps_end: 1.0
  annealing_num_steps: 400
buffer:
  _target_: torchrl.data.TensorDictReplayBuffer
  storage:
    _target_: torchrl.data.LazyTensorStorage
    max_size: 1000
    device: cpu
  sampler:
    _target_: torchrl.data.RandomSampler
  batch_size: 16
loss:
  _target_: ddpg_trl.loss.make_ddpg_loss
  _partial_: true
  gamma: 0.99
  delay_actor: true
  delay_value: true
  loss_function: l2
  reward_bounds: null
  target_statistics: batch
target_update:
  _target_: ddpg_trl.target_update.SoftUpdateWithStatistics
  _partial_: true
  tau: 0.001
optim:
  final_lr_scale: 1.0
  decay_biases_and_norms: false
  actor:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 0.0001
    weight_decay: 0.0
    fused: true
  critic:
    _target_: torch.optim.AdamW
    _partial_: true
    lr: 0.001
    weight_decay: 0.01
    fused: true
collector:
  _target_: torchrl.collectors.Collector
  _partial_: true
  frames_per_batch: 10
  total_frames: 400
  init_random_frames: 100
  device: cpu
trainer:
  _target_: ddpg_trl.trainer.DDPGTrainer
  _partial_: true
  total_frames: 400
  init_random_frames: 100
  eval_every: 200
  eval_episodes: 1
  checkpoint_every: 200
  utd_ratio: 1.0
  final_lr_scale: 1.0
  log_every: 1000
  progress: false
  gamma: 0.99
  video_every: 0
  video_size: 128
  device: cpu
  reward_range:
  - 0.0
  - 1.0
  q_range_tolerance: 0.05
  update_order: sequential
logger: {}
pixels:
  action_repeat: 8
planner: null
task_planner:
  default: mppi
