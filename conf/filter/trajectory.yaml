# Automatic rejection from the pose trajectories (jumps, moving target, lost track, off-consensus end)
name: trajectory
max_step_m: 0.03       # per frame at 32 fps
max_step_deg: 20.0
target_still_m: 0.02
min_valid: 0.9
final_tol_m: 0.03
final_tol_deg: 20.0
