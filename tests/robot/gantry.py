"""A minimal robot that implements only the ``RobotPlugin`` / ``RobotHandle`` contract (a test fixture).

A Cartesian gantry: three slide joints (x, y, z) carry a wrist of three hinges (yaw about z, pitch about
y, roll about x, intersecting at one point) and a hand with a two-finger parallel-jaw gripper, all built
in MjSpec. IK is analytic (no Pinocchio): the wrist angles are the intrinsic z-y-x Euler angles of the
grasp orientation, the slides put the wrist centre where the grasp origin, ``GRASP`` behind it, needs it.

    T_base_ee(q) = trans(x, y, z) @ Rz(yaw) @ Ry(pitch) @ Rx(roll) @ trans(0, 0, GRASP)

The grasp frame is the contract's: origin between the fingertip pads, z = approach, y = closing axis.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from plugins.robot import contacts
from registry import se3
from registry.artifacts import GripperSpec
from registry.contracts import RobotHandle, RobotPlugin

GRASP = 0.12  # m from the wrist centre to the grasp origin
FINGER = (0.008, 0.005, 0.025)  # half sizes of a finger box
PALM = (0.02, 0.05, 0.015)  # half sizes of the palm box
TIP = 0.01  # fingertips beyond the grasp origin
SLIDES = ("x", "y", "z")
HINGES = ("yaw", "pitch", "roll")
FINGERS = ("finger_left", "finger_right")


@dataclass(frozen=True)
class GantryOptions:
    label: str = "gantry"
    travel: tuple[float, float, float] = (1.5, 1.0, 1.2)  # slide ranges: x, y in [-t, t], z in [-0.5, t]
    open: float = 0.04  # per finger (m)
    force: float = 20.0  # N per finger


class GantryRobot(RobotPlugin):
    Options = GantryOptions

    def __init__(self, **options):
        super().__init__(**options)
        self.label = self.opts.label
        t = self.opts.travel
        self.lower = np.array([-t[0], -t[1], -0.5, -np.inf, -np.pi / 2, -np.inf])
        self.upper = np.array([t[0], t[1], t[2], np.inf, np.pi / 2, np.inf])

    @property
    def gripper(self) -> GripperSpec:
        y = self.opts.open + FINGER[1]
        zp = TIP - 2 * FINGER[2] - PALM[2]
        spheres = [[0, s * y, z, 0.008] for s in (1, -1) for z in (0.0, -0.025)]
        spheres += [[0, yy, zp, 0.02] for yy in (-0.03, 0.0, 0.03)]
        return GripperSpec(spheres=np.array(spheres, float), max_opening=2 * self.opts.open, min_width=0.005)

    def _spec(self):
        import mujoco

        child = mujoco.MjSpec()
        parent = child.worldbody
        inertia = {"x": (3.0, 0.05), "y": (2.0, 0.05), "z": (1.0, 0.02), "yaw": (0.2, 1e-3),
                   "pitch": (0.2, 1e-3), "roll": (0.5, 2e-3)}
        damping = {"x": 200.0, "y": 180.0, "z": 150.0, "yaw": 4.0, "pitch": 4.0, "roll": 4.0}
        for k, name in enumerate(SLIDES + HINGES):
            m, i = inertia[name]
            body = parent.add_body(name=name, mass=m, inertia=[i, i, i], gravcomp=1.0)
            axis = np.eye(3)[[0, 1, 2, 2, 1, 0][k]]  # slides x, y, z; hinges about z, y, x
            j = body.add_joint(name=name, axis=axis, damping=damping[name], armature=0.05,
                               type=mujoco.mjtJoint.mjJNT_SLIDE if k < 3 else mujoco.mjtJoint.mjJNT_HINGE)
            limited = np.isfinite(self.lower[k])
            if limited:
                j.range = [self.lower[k], self.upper[k]]
            j.limited = mujoco.mjtLimited.mjLIMITED_TRUE if limited else mujoco.mjtLimited.mjLIMITED_FALSE
            act = child.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=3000.0 if k < 3 else 100.0)
            parent = body
        hand = parent
        kw = dict(contype=2, conaffinity=1)  # robot-robot: no contact; robot-world: contact
        hand.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=PALM, pos=[0, 0, GRASP + TIP - 2 * FINGER[2] - PALM[2]],
                      rgba=[0.2, 0.2, 0.2, 1], **kw)
        hand.add_site(name="grasp", pos=[0, 0, GRASP], size=[0.005] * 3, group=4)
        for side, name in zip((1.0, -1.0), FINGERS):
            f = hand.add_body(name=name, mass=0.05, inertia=[1e-5] * 3, gravcomp=1.0)
            f.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, side, 0], range=[0, self.opts.open],
                        damping=2.0, armature=0.1)
            f.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=FINGER, pos=[0, side * FINGER[1], GRASP + TIP - FINGER[2]],
                       friction=[1.5, 0.05, 0.001], condim=4, priority=1, rgba=[0.3, 0.3, 0.3, 1], **kw)
            act = child.add_actuator(name=f"act_{name}", target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                                     ctrllimited=1, ctrlrange=[0, self.opts.open], forcelimited=1,
                                     forcerange=[-self.opts.force, self.opts.force])
            act.set_to_position(kp=500.0)
        return child

    def attach(self, spec, T_world_base: np.ndarray | None = None) -> None:
        T = np.eye(4) if T_world_base is None else np.asarray(T_world_base, float)
        pos, quat = se3.T_to_mj(T)
        spec.attach(self._spec(), prefix=f"{self.label}/", frame=spec.worldbody.add_frame(pos=pos, quat=quat))

    def bind(self, model, data) -> "GantryHandle":
        return GantryHandle(self, model, data)


class GantryHandle(RobotHandle):
    def __init__(self, robot: GantryRobot, model, data):
        p = f"{robot.label}/"
        self.robot, self.model, self.data = robot, model, data
        self.timestep = float(model.opt.timestep)
        self.home_q = np.array([0.3, 0.0, 0.5, 0.0, 0.0, np.pi])  # hand pointing down
        self.max_opening = 2 * robot.opts.open
        self.gripper = robot.gripper
        self.lower, self.upper = robot.lower, robot.upper
        joints = [model.joint(p + n) for n in SLIDES + HINGES]
        self.qadr = np.array([j.qposadr[0] for j in joints])
        self.dadr = np.array([j.dofadr[0] for j in joints])
        fingers = [model.joint(p + n) for n in FINGERS]
        self.f_qadr = np.array([j.qposadr[0] for j in fingers])
        self.f_dadr = np.array([j.dofadr[0] for j in fingers])
        self.act = np.array([model.actuator(p + f"act_{n}").id for n in SLIDES + HINGES])
        self.f_act = np.array([model.actuator(p + f"act_{n}").id for n in FINGERS])
        self.finger_bodies = [int(model.body(p + n).id) for n in FINGERS]
        self.bodies = contacts.prefixed_bodies(model, p)
        self.site = model.site(p + "grasp").id
        b = model.body(p + "x").id
        import mujoco

        scratch = mujoco.MjData(model)
        mujoco.mj_kinematics(model, scratch)  # the base: where the x carriage sits at q = 0
        self.T_world_base = se3.make(scratch.xmat[b].reshape(3, 3), scratch.xpos[b])

    def reset(self, q: np.ndarray | None = None) -> None:
        import mujoco

        q = self.home_q if q is None else np.asarray(q, float)
        self.data.qpos[self.qadr], self.data.qvel[self.dadr] = q, 0.0
        self.data.qpos[self.f_qadr], self.data.qvel[self.f_dadr] = self.robot.opts.open, 0.0
        self.data.ctrl[self.act] = q
        self.grip(False)
        mujoco.mj_forward(self.model, self.data)

    def q(self) -> np.ndarray:
        return self.data.qpos[self.qadr].copy()

    def qd(self) -> np.ndarray:
        return self.data.qvel[self.dadr].copy()

    def ee_pose(self) -> np.ndarray:
        return se3.make(self.data.site_xmat[self.site].reshape(3, 3), self.data.site_xpos[self.site])

    def fk(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, float)
        R = Rotation.from_euler("ZYX", q[3:6])
        return self.T_world_base @ se3.make(R, q[:3]) @ se3.trans(z=GRASP)

    def ik(self, T_world_ee: np.ndarray, q_init: np.ndarray | None = None, local: bool = False) -> np.ndarray | None:
        q0 = self.q() if q_init is None else np.asarray(q_init, float)
        T = se3.inv(self.T_world_base) @ np.asarray(T_world_ee, float)
        ang = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX")  # pitch in [-pi/2, pi/2]: one branch
        for k in (0, 2):  # unlimited yaw and roll: the turn nearest q_init
            ang[k] += 2 * np.pi * np.round((q0[3 + k] - ang[k]) / (2 * np.pi))
        q = np.concatenate([T[:3, 3] - T[:3, :3] @ [0.0, 0.0, GRASP], ang])
        if np.any(q < self.lower - 1e-9) or np.any(q > self.upper + 1e-9):
            return None
        return q

    def command(self, q: np.ndarray) -> None:
        self.data.ctrl[self.act] = np.clip(np.asarray(q, float), self.lower, self.upper)

    def target(self) -> np.ndarray:
        return self.data.ctrl[self.act].copy()

    def grip(self, close: bool) -> None:
        self.data.ctrl[self.f_act] = 0.0 if close else self.robot.opts.open

    def gripper_opening(self) -> float:
        return float(np.sum(self.data.qpos[self.f_qadr]))

    def touching(self, body_id: int) -> bool:
        return contacts.fingers_touch(self.model, self.data, self.finger_bodies, body_id)

    def arm_collides(self, q: np.ndarray, ignore_bodies: Sequence[int] = (), obstacles: Sequence = ()) -> bool:
        return contacts.arm_collides(self.model, self.data, self.qadr, np.asarray(q, float), self.bodies,
                                     self.finger_bodies, ignore_bodies, obstacles)
