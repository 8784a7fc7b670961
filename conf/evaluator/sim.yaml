# evaluator=sim: the policy closed loop in the embedded MuJoCo world, judged by the task's predicate
name: sim
max_steps: 40          # policy steps before an episode times out
progress_done: 0.9     # the move phase ends once the predicted progress exceeds this and the next predicted pose is within 1 cm / 3 deg of the current one (stack's progress settles at 0.94 in the bowl)
settle_seconds: 1.0    # after the retract, before the success predicate
speed: 0.12            # m/s of the end effector while following the policy
observe: camera        # camera: the configured segmenter and an online tracker (tracker=icp) on the rendered camera; sim: the simulator's poses (oracle=observe)
reanchor_after: 3      # held: the grasp is measured again once the camera sees the object elsewhere in the hand this many steps in a row (0: never)
grasp_attempts: 3      # fingers closed on nothing (the gripper senses it): open, back off along the approach and grasp again, another way; this many tries in all
pass_over: 3           # a predicted pose out of reach: the hand goes to a later one of the horizon, up to this many passed over (also when choosing the grasp, if no grasp carries the object along the whole plan)
resample: 2            # no pose of the horizon in reach: the policy samples another horizon from the same observation (new noise), this many times, before the episode fails ik_unreachable
workers: 2             # processes running episodes at once (an episode depends on (seed, i) alone: the same results in any number)
