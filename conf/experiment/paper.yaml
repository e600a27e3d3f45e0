# @package _global_
# The paper's hyperparameters: these are the component defaults, so this preset changes nothing.
preset: paper
