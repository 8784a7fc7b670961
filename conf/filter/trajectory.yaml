# Automatic rejection from the pose trajectories (jumps, moving target, lost track, off-consensus end)
name: trajectory
max_step_m: 0.06       # per frame at 32 fps; the puppet moves up to ~3.5 cm, a jump is 10-20 cm
max_step_deg: 20.0
target_still_m: 0.02
min_valid: 0.9
final_tol_m: 0.03
final_tol_deg: 20.0
