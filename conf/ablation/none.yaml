# @package _global_
# The full method, nothing ablated: lets one multirun hold it beside the ablations
# (+ablation=none,no_target_net,no_batch_norm,no_target_net_no_batch_norm).
