# UFactory xArm7 (example-robot-data) with an added two-finger parallel-jaw gripper (boxes, MjSpec)
name: urdf
label: xarm7
description: example-robot-data/robots/xarm_description/urdf/xarm7.urdf
ee_frame: link7           # flange frame (= link_eef), z out of the flange
# grasp frame in link7: the added palm (4 cm) and fingers (8 cm) put the pads' centre 8 cm out
grasp_offset: {xyz: [0.0, 0.0, 0.08], rpy: [0.0, 0.0, 0.0]}
base: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
visuals: false            # true: the URDF's visual meshes are drawn (converted to STL if need be)
arm_joints: [joint1, joint2, joint3, joint4, joint5, joint6, joint7]
home: [0.0, -0.52, 0.0, 1.17, 0.0, 1.69, 0.0]   # grasp 0.31 m out, 0.49 m up, pointing down (as the panda home)
arm:
  kp: [4000, 4000, 3500, 3500, 2000, 2000, 2000]   # position actuators (N m / rad)
  # The URDF's effort limits (50/30/20 N m) become MuJoCo joint actuator force limits: joint damping
  # of ~100 N m s / rad would cap joint speed at 50/100 = 0.5 rad/s, so the damping (~0.7 of critical
  # at home and over the table) sits in the actuators (kv, inside the force limit) and the joints keep little.
  kv: [100, 110, 70, 65, 16, 16, 14]
  damping: [2.0, 2.0, 2.0, 2.0, 0.5, 0.5, 0.5]
  armature: [0.1, 0.1, 0.1, 0.1, 0.05, 0.05, 0.05]
  gravcomp: true
  self_collision: false
ik: {restarts: 8, iters: 150, damping: 1.0e-4, pos_tol: 0.005, rot_tol_deg: 3.0, seed: 0}
gripper:
  add:                    # build a parallel-jaw gripper from boxes on ee_frame (the URDF has none)
    palm: [0.03, 0.06, 0.02]      # half sizes (m), centred on the approach axis behind the fingers
    finger: [0.009, 0.006, 0.04]  # half sizes of each finger box; the pads' centre is the grasp origin
    mass: 0.4
  open: 0.04              # per finger joint (m): half of the opening
  closed: 0.0
  kp: 2500
  force: 40               # N per finger
  damping: 5.0
  armature: 0.5
  solref: [-40000, -600]  # as the panda's pads
  friction: [1.5, 0.05, 0.001]
  condim: 4
  max_opening: 0.08
  min_width: 0.005
  spheres:                # [x, y, z, r] in the grasp frame, gripper fully open
    - [0.0, 0.050, 0.03, 0.010]     # finger tips
    - [0.0, -0.050, 0.03, 0.010]
    - [0.0, 0.050, 0.0, 0.010]      # pads: inner faces at the 8 cm opening
    - [0.0, -0.050, 0.0, 0.010]
    - [0.0, 0.050, -0.025, 0.010]
    - [0.0, -0.050, -0.025, 0.010]
    - [0.0, 0.04, -0.065, 0.025]    # palm
    - [0.0, 0.0, -0.065, 0.025]
    - [0.0, -0.04, -0.065, 0.025]
    - [0.0, 0.0, -0.13, 0.05]       # wrist
