# Franka Emika Panda (example-robot-data), Franka hand with actuated fingers
name: urdf
label: panda
description: example-robot-data/robots/panda_description/urdf/panda.urdf
ee_frame: panda_hand
# grasp frame in ee_frame: origin between the fingertip pads, z = approach, y = closing axis
grasp_offset: {xyz: [0.0, 0.0, 0.1034], rpy: [0.0, 0.0, 0.0]}
base: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}   # used when the scene passes no base pose
visuals: false            # true: the URDF's visual meshes are drawn (converted to STL if need be)
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
home: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
arm:
  kp: [4000, 4000, 3500, 3500, 2000, 2000, 2000]   # position actuators (N m / rad)
  damping: [70, 110, 85, 85, 12, 12, 10]   # joint damping (N m s / rad), ~0.7 of critical at home
  armature: [0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05]
  gravcomp: true          # body gravcomp = 1 on every robot body
  self_collision: false   # robot geoms collide with the world, not with each other
ik: {restarts: 8, iters: 150, damping: 1.0e-4, pos_tol: 0.005, rot_tol_deg: 3.0, seed: 0}
gripper:
  joints: [panda_finger_joint1, panda_finger_joint2]
  couple: false           # each finger has its own actuator (the URDF's mimic equality is dropped)
  centred: false          # true: a joint equality keeps the two symmetric (as the real hand's geared fingers);
                          # a finger blocked on release then keeps the other closed too (hang's hanger left with the hand)
  open: 0.04              # per finger joint (m); opening = sum of both
  closed: 0.0             # fully closed target: grip force = min(kp * half width, force)
  kp: 2500
  force: 40               # N per finger, actuator force limit
  damping: 5.0
  armature: 0.5           # reflected inertia of the finger drive (kg): keeps the contacts stiff
  solref: [-40000, -600]  # pad contacts: direct stiffness (N/m) and damping (N s/m), ~1 mm at 40 N; the damping also
                          # stiffens their friction: at 150 a pitcher squeezed 7 mm off its axis crept out of the pads
  friction: [1.5, 0.05, 0.001]   # sliding, torsional (m), rolling: pads resist turning in the grasp
  condim: 4
  max_opening: 0.08
  min_width: 0.005
  # collision spheres [x, y, z, r] in the grasp frame, hand + fingers fully open, for the grasp filter
  spheres:
    - [0.0, 0.050, 0.0, 0.010]       # finger pads: inner faces at the 8 cm opening
    - [0.0, -0.050, 0.0, 0.010]
    - [0.0, 0.050, -0.022, 0.010]
    - [0.0, -0.050, -0.022, 0.010]
    - [0.0, 0.040, -0.042, 0.012]
    - [0.0, -0.040, -0.042, 0.012]
    - [0.0, 0.075, -0.07, 0.033]
    - [0.0, 0.025, -0.07, 0.033]
    - [0.0, -0.025, -0.07, 0.033]
    - [0.0, -0.075, -0.07, 0.033]
    - [0.0, 0.0, -0.14, 0.06]
