# @package _global_
# Low-dimensional observations (the default): the task's features as one vector, "observation".
