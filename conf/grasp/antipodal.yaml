# Antipodal point pairs on the object's mesh, filtered by the gripper's collision spheres
name: antipodal
n_samples: 1000         # surface points (each casts one ray along -normal)
friction_cone_deg: 20   # half-angle: both normals within this of the closing axis
approach_angles: 8      # approach directions sampled around the closing axis
seed: 0
standoff: 0.0           # grasp origin moved back along -z (m); negative = deeper
width_margin: 0.01      # width < max_opening - margin
min_width: 0.005
max_up_deg: 0.0         # the approach z may not point above horizontal (never from below the table)
w_antipodal: 1.0        # score weights
w_top: 0.5
w_centre: 0.5
table_z: 0.0
clearance: 0.0          # extra margin added to every sphere radius (m)
max_grasps: 64
w_com: 1.0              # score for a closing axis through the centre of mass (no twist in the hand)
max_com_offset: 0.04    # m; farther and gravity twists the object about the fingers (a rim pinch)
approach_path: [0.05, 0.10]   # m back along the approach: the way in must be clear at the start
