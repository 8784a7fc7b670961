# @package _global_
# oracle=segmenter: the segmenter reads the simulator's truth (segmenter=sim); every other stage as configured
defaults:
  - override /segmenter: sim
