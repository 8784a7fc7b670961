# @package _global_
# oracle=tracker: the tracker reads the simulator's truth (tracker=sim); every other stage as configured
defaults:
  - override /tracker: sim
