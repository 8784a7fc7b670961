# @package _global_
# oracle=tracker: the tracker reads the simulator's truth (tracker=sim); every other stage as configured.
# The sim tracker cannot track online, so the rollout reads the simulator's poses too (as oracle=observe)
defaults:
  - override /tracker: sim
evaluator:
  observe: sim
