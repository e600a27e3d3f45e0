# DeepMind Control Suite from low-dimensional observations. Task files set domain and task.
_target_: ddpg_trl.envs.make_dmcontrol_env
_partial_: true
domain: ???
task: ???
max_episode_steps: null   # null keeps the suite's time limit (1000 steps)
frame_skip: 1             # action repeat
device: ${device}
