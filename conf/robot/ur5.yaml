# Universal Robots UR5 (example-robot-data) with an added two-finger parallel-jaw gripper (boxes, MjSpec)
name: urdf
label: ur5
description: example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
ee_frame: tool0           # flange frame, z out of the flange
# grasp frame in tool0: the added palm (4 cm) and fingers (8 cm) with the grasp origin 1.2 cm short of the
# fingertips (pads reach the tips, as on a Robotiq hand), so thin objects lying on the table can be pinched
grasp_offset: {xyz: [0.0, 0.0, 0.108], rpy: [0.0, 0.0, 0.0]}
base: {xyz: [0.0, 0.0, 0.0], rpy: [0.0, 0.0, 0.0]}
visuals: false            # true: the URDF's visual meshes are drawn (converted to STL if need be)
arm_joints: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint, wrist_3_joint]
home: [0.0, -1.9, 1.9, -1.571, -1.571, 0.0]
arm:
  kp: [5000, 5000, 4000, 2000, 2000, 2000]
  damping: [150, 150, 100, 15, 15, 10]
  armature: [0.2, 0.2, 0.2, 0.05, 0.05, 0.05]
  gravcomp: true
  self_collision: false
ik: {restarts: 8, iters: 150, damping: 1.0e-4, pos_tol: 0.005, rot_tol_deg: 3.0, seed: 0}
gripper:
  add:                    # build a parallel-jaw gripper from boxes on ee_frame (the URDF has none)
    palm: [0.03, 0.06, 0.02]      # half sizes (m), centred on the approach axis behind the fingers
    finger: [0.009, 0.006, 0.04]  # half sizes of each finger box (8 cm fingers)
    tip: 0.012                    # fingertips this far beyond the grasp origin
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
    - [0.0, 0.050, 0.004, 0.008]    # finger tips
    - [0.0, -0.050, 0.004, 0.008]
    - [0.0, 0.050, -0.02, 0.010]    # fingers
    - [0.0, -0.050, -0.02, 0.010]
    - [0.0, 0.050, -0.05, 0.010]
    - [0.0, -0.050, -0.05, 0.010]
    - [0.0, 0.04, -0.093, 0.025]    # palm
    - [0.0, 0.0, -0.093, 0.025]
    - [0.0, -0.04, -0.093, 0.025]
    - [0.0, 0.0, -0.16, 0.05]       # wrist
  # kept from the grasped object by the grasp filter, for its tracked pose's few mm: a finger planned 0.5 mm
  # past place's mug handle tipped the mug (12 of 20 slips; 5 mm: none). The panda keeps none: its palm
  # must pass close under place's nozzle, and 3-5 mm left it 0-4 grasps there
  padding: 0.005
