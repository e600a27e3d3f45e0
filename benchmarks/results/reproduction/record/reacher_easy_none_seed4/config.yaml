task_name: reacher_easy
reward_range:
- 0.0
- 1.0
step_reward_range:
- 0.0
- 1.0
seed: 4
total_frames: 300000
init_random_frames: 5000
n_steps: 1
eval_every: 10000
eval_episodes: 5
checkpoint_every: 50000
checkpoint_keep: 3
device: cpu
threads: 1
compile: auto
progress: false
run_dir: benchmarks/runs/reproduction/reacher_easy_none_seed4
resume: auto
env:
  _target_: ddpg_trl.envs.make_dmcontrol_env
  _partial_: true
  domain: reacher
  task: easy
  max_episode_steps: null
  frame_skip: 1
  device: cpu
network:
  hidden_sizes:
  - 400
  - 300
  batch_norm: true
  final_init: 0.003
  critic_action_layer: 1
  layer_norm: false
  bn_momentum: 0.1
  actor_output_norm: false
  actor:
    _target_: ddpg_trl.networks.make_actor
    _partial_: true
    hidden_sizes:
    - 400
    - 300
    batch_norm: true
    final_init: 0.003
    layer_norm: false
    bn_momentum: 0.1
    output_norm: false
  critic:
    _target_: ddpg_trl.networks.make_critic
    _partial_: true
    hidden_sizes:
    - 400
    - 300
    batch_norm: true
    final_init: 0.003
    action_layer: 1
    layer_norm: false
    bn_momentum: 0.1
exploration:
  _target_: torchrl.modules.OrnsteinUhlenbeckProcessModule
  _partial_: true
  theta: 0.15
  sigma: 0.2
  mu: 0.0
  dt: 1.0
  eps_init: 1.0
  eps_end: 1.0
  annealing_num_steps: 300000
buffer:
  _target_: torchrl.data.TensorDictReplayBuffer
  storage:
    _target_: torchrl.data.LazyTensorStorage
    max_size: 1000000
    device: cpu
  sampler:
    _target_: torchrl.data.RandomSampler
  batch_size: 64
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
  _target_: ddpg_trl.collector.ResumableCollector
  _partial_: true
  frames_per_batch: 10
  total_frames: 300000
  init_random_frames: 5000
  device: cpu
  compile_policy: true
  num_envs: 1
  policy_sync_every: 0
trainer:
  _target_: ddpg_trl.trainer.DDPGTrainer
  _partial_: true
  total_frames: 300000
  init_random_frames: 5000
  eval_every: 10000
  checkpoint_every: 50000
  utd_ratio: 1.0
  log_every: 1000
  sample_ahead: 16
  policy_sync_every: 0
  progress: false
  device: cpu
  reward_range:
  - 0.0
  - 1.0
  q_range_tolerance: 0.05
  gamma: 0.99
learner:
  _target_: ddpg_trl.learner.DDPGLearner
  _partial_: true
  update_order: sequential
  final_lr_scale: 1.0
  total_frames: 300000
  init_random_frames: 5000
  compile: true
  skip_guards: true
  cudagraphs: false
evaluator:
  _target_: ddpg_trl.evaluation.Evaluator
  _partial_: true
  episodes: 5
  gamma: 0.99
  video_every: 0
  video_size: 128
policy:
  _target_: tensordict.nn.TensorDictSequential
  _partial_: true
n_step_returns:
  _target_: ddpg_trl.nstep.NStepReturns
  n_steps: 1
  gamma: 0.99
logger: {}
pixels:
  action_repeat: 4
planner: null
task_planner:
  ilqg:
    horizon: 30
