# Align the green mug on top of the blue mug (the seed's Table 4.1, "align"): a task from the object
# library alone, no code. Frames as in place.yaml; the target mug's frame has its handle along +x.
name: align
prompt: Align the green mug on top of the blue mug
grasp:
  name: green mug
  type: mug
  color: green
  dims: {radius: 0.032, height: 0.09, wall: 0.006, handle: 0.035}
  mass: 0.15
  friction: 1.2
target:
  name: blue mug
  type: mug
  color: blue
  dims: {radius: 0.032, height: 0.09, wall: 0.006, handle: 0.035}
  mass: 0.3                  # kg, a ceramic mug (the rollout's target is a free body)
  # handle towards the camera and away from the arm (-y, +x): at the goal both handles are in view. With
  # them towards +y (away from the camera) the green mug's final turn was the tracker's held guess: every
  # demo ended 31-171 deg from the truth and the filter kept 0-2 of 15 (docs/design-notes.md, align)
  pose: {xyz: [0.60, 0.15, 0.0], yaw: -0.7853982}
scenes:
  region: {x: [0.38, 0.62], y: [-0.30, -0.08], yaw: [-3.14159265, 3.14159265]}
  min_clearance: 0.08
  demo_seed: 0
  eval_seed: 1000
# resting on the target's rim, handles aligned
goal: {xyz: [0.0, 0.0, 0.09], rpy: [0.0, 0.0, 0.0]}
final_action: {type: set_down, via: [0.0, 0.0, 0.16]}
release: open
success:
  xy_tol: 0.015              # on the rim: farther and it falls off
  z_tol: 0.01
  tilt_tol_deg: 15.0
  yaw_tol_deg: 25.0          # handles aligned
