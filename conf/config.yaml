# Root config of `python -m ddpg_trl.train`. Pick a task with +task=NAME; the defaults are the paper's.
defaults:
  - base_train          # the structured schema (ddpg_trl/config.py): typos in top-level keys fail
  - _self_
  - env: dmcontrol
  - network: mlp
  - exploration: ou
  - buffer: memory
  - loss: ddpg
  - target_update: soft
  - optim: adam
  - collector: default
  - trainer: default
  - logger: csv
  - obs: state          # state | pixels | pixels_state
  - experiment: paper
  - override hydra/launcher: local   # joblib, jobs sized to the cores (conf/hydra/launcher/local.yaml)

reward_range: [0.0, 1.0]   # every dm_control task's rewards lie in [0, 1]; Gymnasium task files set theirs
seed: 0
total_frames: 1_000_000
init_random_frames: 5_000
eval_every: 10_000
eval_episodes: 5
checkpoint_every: 50_000
device: cpu
threads: 1
progress: true
run_dir: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: runs/${task_name}/${now:%Y-%m-%d_%H-%M-%S}_seed${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${task_name}_seed${seed}_${hydra.job.num}
  job:
    chdir: false
