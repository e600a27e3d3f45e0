# Ornstein-Uhlenbeck noise (paper), reset at each episode start (is_init).
# The noise scale eps goes linearly from eps_init to eps_end over annealing_num_steps collected frames;
# eps_init == eps_end (the paper's setting) means no annealing.
_target_: torchrl.modules.OrnsteinUhlenbeckProcessModule
_partial_: true
theta: 0.15
sigma: 0.2
mu: 0.0
dt: 1.0                   # one unit per agent step: correlation time ~7 steps (TorchRL's 0.01: ~670)
eps_init: 1.0
eps_end: 1.0
annealing_num_steps: ${total_frames}
