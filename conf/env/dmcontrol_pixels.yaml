# DeepMind Control Suite through pixels (obs=pixels or obs=pixels_state). Task files set domain and task.
_target_: ddpg_trl.pixel_env.make_dmcontrol_pixel_env
_partial_: true
domain: ???
task: ???
size: 64                  # observed frames are size x size (paper: 64; 84 is the later convention)
render_size: null         # render at this size and Resize to `size`; null renders at `size`
camera_id: null           # null: the domain's usual camera (2 for quadruped, 0 otherwise)
stack_mode: paper         # paper: renderings inside one repeated action; agent: last agent observations
action_repeat: 3          # simulator steps per action (paper 3; task files give the PlaNet/DrQ values)
frame_stack: 3            # frames per observation (paper mode: must equal action_repeat)
grayscale: false
state: false              # also keep the low-dimensional features as "observation"
render_quality: fast      # fast (faithful, tuned for CPU renderers) | aliased (no multisampling) | default
max_episode_steps: null   # null keeps the suite's time limit (1000 simulator steps)
device: ${device}
