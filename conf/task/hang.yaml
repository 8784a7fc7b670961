# Hang the blue clothes hanger onto the white rack (the seed's Table 4.1, "hang"). Frames as in place.yaml.
# The rack's rail is cantilevered from a post at its back (-x) and open at its front end (+x, towards the
# robot): the hanger, held upright by its bottom bar, threads its hook onto the rail's end and slides on.
name: hang
prompt: Hang the clothes hanger onto the rack
grasp:
  name: blue clothes hanger
  type: hanger
  color: blue
  # lying flat: bottom bar along x, hook along +y; a 2.5 cm thick trouser bar, the rest 1 cm thin
  dims: {span: 0.30, body: 0.14, neck: 0.06, hook_gap: 0.04, hook_drop: 0.035, bar: 0.012, thick: 0.025,
         thin: 0.01}
  mass: 0.1
  friction: 1.0
target:
  name: white rack
  type: rack
  color: white
  dims: {height: 0.40, rail: 0.20, bar: 0.012, post: 0.025, base: [0.12, 0.16, 0.012]}
  mass: 2.0                  # kg, a weighted base (the rollout's target is a free body)
  pose: {xyz: [0.64, 0.12, 0.0], yaw: 3.14159265}   # the rail's open end points at the robot
scenes:
  # lying flat, the hook pointing left (+y, within 35 deg)
  region: {x: [0.38, 0.50], y: [-0.28, -0.16], yaw: [-0.6, 0.6]}
  min_clearance: 0.06
  demo_seed: 0
  eval_seed: 1000
# hanging from the rail 2 cm in from its end: the hanger's plane across the rail, hook up, the hook's top bar
# 1 cm above the rail (it drops onto it when released); computed with plugins.sim.shapes.hook_seat
goal: {xyz: [-0.025, 0.0, 0.322], rpy: [1.5707963, 0.0, 1.5707963]}
# in front of the rail's end at the goal's height, then one straight slide along the rail
final_action: {type: slide_in, via: [0.155, 0.0, 0.322]}
release: open
success:
  xy_tol: 0.05               # on the rail (it may slide along it a little)
  z_tol: 0.02                # hanging from the hook, not fallen
  tilt_tol_deg: 20.0
  yaw_tol_deg: 20.0          # hanging plumb (no swing about the rail)
  max_speed: 0.2            # still swinging a little on the rail is still hanging
  max_ang_speed: 5.0
