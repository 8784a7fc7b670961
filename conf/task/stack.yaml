# Stack the yellow bowl inside the blue bowl (the seed's Table 4.1, "stack"). Frames as in place.yaml.
name: stack
prompt: Stack the yellow bowl inside the blue bowl
grasp:
  name: yellow bowl
  type: bowl
  color: yellow
  dims: {radius: 0.032, bottom: 0.028, height: 0.04, wall: 0.005}   # held across its rim: steep walls
  mass: 0.08
  friction: 1.2
target:
  name: blue bowl
  type: bowl
  color: blue
  dims: {radius: 0.08, bottom: 0.05, height: 0.05, wall: 0.006}
  mass: 0.3                  # kg, a ceramic bowl (the rollout's target is a free body)
  pose: {xyz: [0.60, 0.15, 0.0], yaw: 3.14159265}   # +x of its frame faces the robot, as in the other tasks: the transport arrives from the front
scenes:
  region: {x: [0.38, 0.60], y: [-0.30, -0.10], yaw: [-3.14159265, 3.14159265]}
  min_clearance: 0.08
  demo_seed: 0
  eval_seed: 1000
# nested: resting on the blue bowl's bottom
goal: {xyz: [0.0, 0.0, 0.006], rpy: [0.0, 0.0, 0.0]}
final_action: {type: set_down, via: [0.0, 0.0, 0.12]}
release: open
success:
  xy_tol: 0.025
  z_tol: 0.01
  tilt_tol_deg: 15.0
