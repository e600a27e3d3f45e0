# Additive Gaussian noise N(mean, std) * sigma, sigma annealed from sigma_init to sigma_end.
_target_: torchrl.modules.AdditiveGaussianModule
_partial_: true
mean: 0.0
std: 0.1
sigma_init: 1.0
sigma_end: 1.0
annealing_num_steps: ${total_frames}
