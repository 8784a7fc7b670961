# Insert the green book into the red shelf (the seed's Table 4.1, "insert"). Frames as in place.yaml; the
# shelf is open at its front (+x of its frame, facing the robot) and at the top, three slots side by side.
name: insert
prompt: Insert the book in the shelf
grasp:
  name: green book
  type: book
  color: green
  dims: {size: [0.11, 0.03, 0.13]}    # depth (slides in along x), thickness, height
  mass: 0.2
  friction: 1.2
target:
  name: red shelf
  type: shelf
  color: red
  dims: {depth: 0.14, height: 0.06, slot: 0.07, board: 0.012, slots: 3}   # lower than the book: the hand holds it above
  mass: 3.0                  # kg, a wooden shelf (the rollout's target is a free body)
  pose: {xyz: [0.62, 0.16, 0.0], yaw: 3.14159265}   # open front faces the robot (-x)
scenes:
  # the book is symmetric end for end: a start within 90 deg of its slotted direction (world yaw pi; the hand never turns
  # it round by more than a quarter turn)
  region: {x: [0.38, 0.56], y: [-0.30, -0.10], yaw: [1.5707963, 4.712389]}
  min_clearance: 0.08
  demo_seed: 0
  eval_seed: 1000
# upright in the middle slot, 1 cm above the table (it drops onto it when released)
goal: {xyz: [0.0, 0.0, 0.01], rpy: [0.0, 0.0, 0.0]}
# in front of the slot at the goal's height, then one straight slide in
final_action: {type: slide_in, via: [0.20, 0.0, 0.01]}
release: open
success:
  xy_tol: 0.02               # fully inside the middle slot
  z_tol: 0.015               # resting on the table (1 cm below the goal)
  tilt_tol_deg: 10.0         # upright
