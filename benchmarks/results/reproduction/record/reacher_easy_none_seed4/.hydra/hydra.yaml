hydra:
  runtime:
    choices:
      ablation: none
      buffer: memory
      collector: default
      env: dmcontrol
      experiment: paper
      experiment/obs@_global_: paper_state
      exploration: ou
      hydra/callbacks: null
      hydra/env: default
      hydra/help: default
      hydra/hydra_help: default
      hydra/hydra_logging: default
      hydra/job_logging: default
      hydra/launcher: local
      hydra/output: default
      hydra/sweeper: basic
      logger: none
      loss: ddpg
      network: mlp
      obs: state
      task: reacher_easy
