# Place the mug under the coffee machine (the seed's Table 4.1, "place").
# World frame: table top at z = 0, robot base at the origin, x away from the robot, z up.
# Target frame: origin at the centre of the target's footprint on the table, z up,
# x out of its open front (yaw = pi: the front faces the robot, so the hand reaches in straight).
name: place
prompt: Place the mug under the coffee machine
grasp:
  name: purple mug            # "<basic_color> <object_type>", as the prompter extracts it
  type: mug
  color: purple
  dims: {radius: 0.032, height: 0.09, wall: 0.006, handle: 0.035}
  mass: 0.15
  friction: 1.2
target:
  name: blue coffee machine
  type: coffee_machine
  color: blue
  dims: {base: [0.18, 0.16, 0.015], column: 0.05, height: 0.30, overhang: 0.12, nozzle: 0.24}
  mass: 3.0                  # kg, a coffee machine (the rollout's target is a free body)
  pose: {xyz: [0.62, 0.18, 0.0], yaw: 3.14159265}   # open front faces the robot (-x)
scenes:
  # initial poses of the grasped object, sampled uniformly; demo and held-out scenes use disjoint seeds
  region: {x: [0.38, 0.62], y: [-0.30, -0.10], yaw: [-3.14159265, 3.14159265]}
  min_clearance: 0.08        # metres between the objects' footprints
  demo_seed: 0
  eval_seed: 1000
# the grasped object's pose in the target frame when the task is done
goal: {xyz: [0.0, 0.0, 0.015], rpy: [0.0, 0.0, 0.0]}
# last segment of the demonstrated motion, in the target frame
final_action: {type: set_down, via: [0.16, 0.0, 0.06]}
release: open                # open: let go in place; return: carry back to the start pose
success:
  xy_tol: 0.03               # mug centre within this of the nozzle axis
  z_tol: 0.01                # mug bottom resting on the base
  tilt_tol_deg: 15.0         # upright
# the embedded world's fixed ZED-like camera (optional; these are the defaults): position, the point it
# looks at (world z up in the image), vertical field of view in degrees (plugins/sim/camera.py).
camera: {pos: [0.5, -0.8, 0.5], lookat: [0.5, 0.02, 0.12], fovy: 60.0}
