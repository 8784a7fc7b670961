# Pour water from the blue pitcher into the orange teacup (the seed's Table 4.1, "pour"). Frames as in
# place.yaml. The pitcher (a tall jug without a handle, so a hand takes it by its body from the side)
# pours over its -x lip; its water is 12 small spheres, present in the evaluation only. Success: enough of them end up in the cup after the pitcher is returned.
name: pour
prompt: Pour water into the teacup     # the prompter reads "water" as the pitcher that holds it
grasp:
  name: blue pitcher
  type: pitcher
  color: blue
  dims: {radius: 0.03, height: 0.12, wall: 0.005, handle: 0.0}
  mass: 0.12
  friction: 1.2
target:
  name: orange teacup
  type: teacup
  color: orange
  dims: {radius: 0.045, height: 0.06, wall: 0.005, handle: 0.025}
  mass: 0.2                  # kg, a teacup (the rollout's target is a free body)
  pose: {xyz: [0.62, 0.12, 0.0], yaw: 3.14159265}   # +x of the cup's frame faces the robot
particles: {count: 12, radius: 0.007, mass: 0.002, friction: 0.1, damping: 0.01, color: [0.55, 0.8, 1.0]}
scenes:
  # its pour lip (-x) away from the robot within 60 deg: the jug looks the same all round, so the video
  # model would not turn it; the puppet turns it to the goal's yaw
  region: {x: [0.38, 0.58], y: [-0.30, -0.10], yaw: [2.0944, 4.1888]}
  min_clearance: 0.08
  demo_seed: 0
  eval_seed: 1000
# tilted 115 deg about its y axis through its middle, the lip 2 cm above the cup's near rim, the mouth over
# the cup; upright before the tilt (the via), it hovers 1 cm above the rim on the robot's side
goal: {xyz: [0.1161, 0.0, 0.1579], rpy: [0.0, -2.0071, 0.0]}
final_action: {type: tilt, axis: [0.0, 1.0, 0.0], angle_deg: -115.0, pivot: [0.0, 0.0, 0.06]}
dwell: 1.0                   # seconds held at the end of the pour before the retract
release: return              # carry the pitcher back to where it stood, then let go
success:
  particles_inside: 0.6      # fraction of the water in the cup after the retract
