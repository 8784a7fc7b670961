# @package _global_
# oracle=mesh: the mesh reads the simulator's truth (mesh=sim); every other stage as configured
defaults:
  - override /mesh: sim
