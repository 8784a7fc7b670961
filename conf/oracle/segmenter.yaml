# @package _global_
# oracle=segmenter: the segmenter reads the simulator's truth (segmenter=sim); every other stage as configured.
# The sim segmenter re-renders a generated video's hidden record, which the rollout's camera frames do not
# carry, so the rollout reads the simulator's poses too (as oracle=observe)
defaults:
  - override /segmenter: sim
evaluator:
  observe: sim
