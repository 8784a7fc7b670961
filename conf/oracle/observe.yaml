# @package _global_
# oracle=observe: the rollout reads the objects' poses from the simulator (no camera, no tracking)
evaluator:
  observe: sim
