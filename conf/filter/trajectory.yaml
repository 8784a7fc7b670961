# Automatic rejection from the pose trajectories and meshes (jumps, moving target or camera, lost track,
# passing through the target, off-consensus end)
name: trajectory
max_step_m: 0.06       # per frame at 32 fps; the puppet moves up to ~3.5 cm, a jump is 10-20 cm
max_step_deg: 20.0
turn_surface_m: 0.01    # ... a turn counts where it moves the surface this much (a round object's flips do not)
target_still_m: 0.02   # in the camera frame: a moving camera moves the target too
near_target_m: 0.05    # ... judged only while the grasped object is farther than this from the target
min_valid: 0.9         # share of frames the tracker must have ...
min_valid_end: 0.5     # ... and of the last fifth (a morphed object is lost and stays lost)
final_tol_m: 0.03      # from the consensus final pose (the medoid of all demos' final poses); a task's
                       # demo_tol_m where tighter
final_tol_deg: 20.0
pass_through: 0.05     # share of points inside the other object ...
pass_through_away_m: 0.05  # ... while this far from the demo's own end (a mug in a machine, a bowl in a bowl)
