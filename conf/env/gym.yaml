# Gymnasium environments (MuJoCo tasks, Pendulum-v1). Task files set env_name.
_target_: ddpg_trl.envs.make_gym_env
_partial_: true
env_name: ???
max_episode_steps: null   # null keeps Gymnasium's time limit
frame_skip: 1
device: ${device}
