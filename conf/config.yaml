# Root config of `python -m ddpg_trl.train`. Pick a task with +task=NAME; the defaults are the paper's.
defaults:
  - base_train          # the structured schema (ddpg_trl/config.py): typos in top-level keys fail
  - _self_
  - env: dmcontrol
  - network: mlp
  - exploration: ou
  - buffer: memory
  - loss: ddpg
  - collector: default
  - logger: csv
  - experiment: paper   # the hyperparameters: paper | modern | modern_ln | modern_plus | td3
  - obs: state          # the observations: state | pixels | pixels_state (after experiment, which reads it)
  - override hydra/launcher: local   # joblib, jobs sized to the cores (conf/hydra/launcher/local.yaml)

reward_range: [0.0, 1.0]   # every dm_control task's rewards lie in [0, 1]; Gymnasium task files set theirs
# What one agent step can pay: an action repeated k times (env.frame_skip, env.action_repeat) sums k rewards.
step_reward_range: ${ddpg_trl.repeated:${reward_range},${oc.select:env.frame_skip,1},${oc.select:env.action_repeat,1}}
seed: 0
total_frames: 1_000_000
init_random_frames: 5_000
eval_every: 10_000
eval_episodes: 5
checkpoint_every: 50_000
device: cpu
threads: auto   # torch threads: N, or auto (OMP_NUM_THREADS or every core, up to 4, for a run alone; 1 per job in a sweep)
compile: auto   # torch.compile the update and the acting policy: true | false | auto (true when a run learns for 50k frames or more)
progress: true
checkpoint_keep: 3       # checkpoint files kept, newest first (0: every one)
run_dir: ${hydra:runtime.output_dir}

# Adam for both networks; weight decay 1e-2 on the critic only (paper), applied decoupled from Adam's moments
# (AdamW: w <- w - lr * 1e-2 * w each step). The paper does not give its form; as an L2 term through Adam it
# flattens the critic's action dependence and the policy never moves (docs/paper_preset.md).
optim:
  final_lr_scale: 1.0       # rates fall linearly to this fraction by total_frames (1: constant, paper)
  decay_biases_and_norms: false   # weight decay on weight matrices only, not on biases and batch-norm affine
  actor:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 1.0e-4
    weight_decay: 0.0
    fused: true             # one fused kernel per step: about 3x faster than the loop on CPU
  critic:
    _target_: torch.optim.AdamW   # with weight_decay 0 (the modern presets) it is exactly Adam
    _partial_: true
    lr: 1.0e-3
    weight_decay: 1.0e-2
    fused: true

# theta' <- tau * theta + (1 - tau) * theta' after every gradient step, for weights and batch-norm
# statistics (TorchRL's SoftUpdate, extended to buffers: see ddpg_trl/target_update.py).
target_update:
  _target_: ddpg_trl.target_update.SoftUpdateWithStatistics
  _partial_: true
  tau: 0.001

# The training loop (ddpg_trl/trainer.py): what it does when, in collected frames.
trainer:
  _target_: ddpg_trl.trainer.DDPGTrainer
  _partial_: true
  total_frames: ${total_frames}
  init_random_frames: ${init_random_frames}
  eval_every: ${eval_every}
  checkpoint_every: ${checkpoint_every}
  utd_ratio: 1.0            # gradient steps per collected frame (paper: one per environment step)
  log_every: 1000           # frames between logged loss averages and frames/s
  sample_ahead: 16           # minibatches drawn from the replay in one call (1: one per update)
  policy_sync_every: ${oc.select:collector.policy_sync_every,0}  # the collector node's (0: never)
  progress: ${progress}
  device: ${device}           # sampled batches go here (the networks live there)
  reward_range: ${step_reward_range}  # the critic's mean Q is checked against reward_range / (1 - gamma); null: never
  q_range_tolerance: 0.05    # slack of that check, as a fraction of the range's width
  gamma: ${loss.gamma}

# The update (ddpg_trl/learner.py): losses, optimisers, learning-rate schedule, target update.
learner:
  _target_: ddpg_trl.learner.DDPGLearner
  _partial_: true
  update_order: sequential  # critic step, then the actor's loss through the updated critic (paper); joint: one pass, both through the critic before its step
  final_lr_scale: ${oc.select:optim.final_lr_scale,1.0}  # an optim node of your own may leave it out
  total_frames: ${total_frames}
  init_random_frames: ${init_random_frames}
  compile: ${ddpg_trl.compiled:${compile},${total_frames},${init_random_frames}}  # torch.compile the loss's forward and backward passes
  skip_guards: true        # compiled: after 10 updates, skip torch.compile's guard checks on batches laid out as before
  cudagraphs: false        # record the whole update as one CUDA graph and replay it (device=cuda only)

# What the collector runs: called with the actor and the exploration module (TorchRL's sequence of the two:
# the actor writes "action", the exploration module adds its noise to it).
policy:
  _target_: tensordict.nn.TensorDictSequential
  _partial_: true

# With n_steps > 1, appended to the buffer's transforms: the rewards of n steps summed, and ("next", obs)
# moved n steps ahead, as transitions are stored (ddpg_trl/nstep.py, on TorchRL's MultiStepTransform).
n_step_returns:
  _target_: ddpg_trl.nstep.NStepReturns
  n_steps: ${n_steps}
  gamma: ${loss.gamma}

# The test episodes (ddpg_trl/evaluation.py).
evaluator:
  _target_: ddpg_trl.evaluation.Evaluator
  _partial_: true
  episodes: ${eval_episodes}
  gamma: ${loss.gamma}     # discount of the observed returns the critic's estimates are compared with
  video_every: 0           # record a test episode every N evaluations to run_dir/videos (0: never)
  video_size: 128          # dm_control video frames are video_size x video_size

hydra:
  run:
    dir: runs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${task_name}_seed${seed}_${hydra.job.num}
  job:
    chdir: false
