"""A robot arm from a URDF, driven entirely by its YAML (``conf/robot/*.yaml``; options in
``plugins/robot/options.py``).

One class serves every arm: the YAML names the description file, the arm joints, the end-effector frame
and the grasp offset, the home pose, the gains and the gripper. MuJoCo loads the same URDF as Pinocchio
(``description.py``: mesh paths made absolute, meshes MuJoCo cannot read converted to STL, visuals
dropped), gets position actuators, gravity compensation and finger friction in MjSpec (``mjcf.py``), and
is attached to the scene at ``T_world_base`` under the prefix ``<label>/``. Pinocchio solves IK on the
arm joints (fingers locked open) in the robot's base frame (``kinematics.py``); the handle maps it to the
world. Everything is checked at construction: a description the plugin cannot use is one ConfigError
line naming the YAML key.

The grasp frame (``T_world_ee`` of the contract): origin between the fingertips, z along the approach
direction, y along the finger closing axis. It is ``grasp_offset`` in ``ee_frame``.

A URDF without a moving gripper (the UR5) can get one from ``gripper.add``: a box palm and two prismatic
box fingers on ``ee_frame``, built in MjSpec only; Pinocchio needs no fingers (they would be locked for
IK anyway), only the grasp frame, which ``grasp_offset`` gives.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from plugins.robot import contacts, description, mjcf
from plugins.robot.kinematics import ArmKinematics
from plugins.robot.options import UrdfRobotOptions, pose_spec
from registry import se3
from registry.artifacts import GripperSpec
from registry.contracts import RobotHandle, RobotPlugin
from registry.options import ConfigError, plain


class UrdfRobot(RobotPlugin):
    """Any URDF arm, configured by ``conf/robot/<name>.yaml``."""

    version = "1"
    Options = UrdfRobotOptions

    def __init__(self, **options: Any):
        super().__init__(**plain(options))
        o: UrdfRobotOptions = self.opts
        self.label = o.label
        self.prefix = f"{self.label}/"
        self.urdf_path = description.locate(o.description)
        tree = description.parse_urdf(self.urdf_path)
        description.check_urdf(tree, self.urdf_path, o.arm_joints, o.ee_frame, o.gripper.joints)
        # MuJoCo's URDF (meshes converted now, so that an unreadable one fails here, not at attach)
        self.mj_text, self.root_link = description.mujoco_urdf(self.urdf_path, tree, visuals=o.visuals)
        self.ee_frame = o.ee_frame
        self.T_ee_grasp = se3.from_spec(pose_spec(o.grasp_offset))
        self.T_world_base_default = se3.from_spec(pose_spec(o.base))
        self.arm_joints: list[str] = list(o.arm_joints)
        self.home_q = np.asarray(o.home, dtype=float)
        g = o.gripper
        self.finger_joints: list[str] = list(g.joints)
        if g.add:
            self.finger_joints = [f"{self.label}_finger_left", f"{self.label}_finger_right"]
        nf = len(self.finger_joints)
        self.max_opening = float(g.max_opening)
        self.q_open = [float(v) for v in mjcf.per_joint(g.open, nf)]
        self.q_closed = [float(v) for v in mjcf.per_joint(g.closed, nf)]
        try:
            self.kin = ArmKinematics(self.urdf_path, self.arm_joints, self.ee_frame, self.T_ee_grasp,
                                     dict(zip(self.finger_joints, self.q_open)), seed=o.ik.seed)
        except ValueError as e:
            raise ConfigError(f"robot.description: {' '.join(str(e).split())}") from None
        except Exception as e:  # noqa: BLE001 -- Pinocchio's parser errors are one line too
            raise ConfigError(f"robot.description: Pinocchio cannot load {self.urdf_path}: "
                              f"{' '.join(str(e).split())}") from None

    @property
    def gripper(self) -> GripperSpec:
        g = self.opts.gripper
        return GripperSpec(spheres=np.asarray(g.spheres, dtype=float).reshape(-1, 4),
                           max_opening=self.max_opening, min_width=float(g.min_width), padding=float(g.padding))

    # -- MuJoCo
    def build_spec(self):
        """The robot alone as an ``MjSpec`` (arm, gripper, actuators, grasp site), base at the origin."""
        return mjcf.build_spec(self.mj_text, self.opts, self.finger_joints, self.q_open, self.q_closed,
                               self.T_ee_grasp)

    def attach(self, spec, T_world_base: np.ndarray | None = None) -> None:
        """Attach the robot to ``spec`` at ``T_world_base`` (default: the YAML's ``base``), names prefixed
        ``<label>/``."""
        T = self.T_world_base_default if T_world_base is None else np.asarray(T_world_base, float)
        child = self.build_spec()
        pos, quat = se3.T_to_mj(T)
        frame = spec.worldbody.add_frame(pos=pos, quat=quat)
        spec.attach(child, prefix=self.prefix, frame=frame)

    def bind(self, model, data) -> "UrdfRobotHandle":
        return UrdfRobotHandle(self, model, data)


class UrdfRobotHandle(RobotHandle):
    """One ``UrdfRobot`` inside a compiled scene. (``model``, ``qadr``, ``root_body``, ``finger_bodies``
    are implementation details, not the contract.)"""

    def __init__(self, robot: UrdfRobot, model, data):
        import mujoco

        self.mj = mujoco
        self.robot = robot
        self.model, self.data = model, data
        self.timestep = float(model.opt.timestep)
        p = robot.prefix
        self.home_q = robot.home_q.copy()
        self.max_opening = robot.max_opening
        self.gripper = robot.gripper
        jid = [model.joint(p + j).id for j in robot.arm_joints]
        self.qadr = np.array([model.jnt_qposadr[j] for j in jid])
        self.dadr = np.array([model.jnt_dofadr[j] for j in jid])
        self.lower, self.upper = robot.kin.lower, robot.kin.upper
        self.act = np.array([model.actuator(p + f"act_{j}").id for j in robot.arm_joints])
        fid = [model.joint(p + j).id for j in robot.finger_joints]
        self.f_qadr = np.array([model.jnt_qposadr[j] for j in fid], dtype=int)
        self.f_dadr = np.array([model.jnt_dofadr[j] for j in fid], dtype=int)
        self.f_act, self.f_open, self.f_closed = [], [], []
        for i, j in enumerate(robot.finger_joints):
            name = p + f"act_{j}"
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name) >= 0:
                self.f_act.append(model.actuator(name).id)
                self.f_open.append(robot.q_open[i])
                self.f_closed.append(robot.q_closed[i])
        self.f_act = np.array(self.f_act, dtype=int)
        g = robot.opts.gripper
        self.opening_scale, self.opening_offset = float(g.opening_scale), float(g.opening_offset)
        self.site = model.site(p + "grasp").id
        self.root_body = model.body(p + robot.root_link).id
        self.finger_bodies = sorted({int(model.jnt_bodyid[j]) for j in fid})
        self.robot_bodies = contacts.prefixed_bodies(model, p)
        scratch = mujoco.MjData(model)
        mujoco.mj_kinematics(model, scratch)
        T_world_root = se3.make(scratch.xmat[self.root_body].reshape(3, 3), scratch.xpos[self.root_body])
        # Pinocchio's base is the URDF root; MuJoCo's root body may sit below a fixed joint of it ("world")
        self.T_world_base = T_world_root @ se3.inv(robot.kin.frame_pose(robot.root_link))
        self.T_base_world = se3.inv(self.T_world_base)
        self._closed = False
        self._shapes = None  # the arm's geoms for checks against perceived meshes, built on first use

    # -- state
    def reset(self, q: np.ndarray | None = None) -> None:
        q = self.home_q if q is None else np.asarray(q, float)
        d = self.data
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = 0.0
        d.qpos[self.f_qadr] = self.robot.q_open
        d.qvel[self.f_dadr] = 0.0
        d.ctrl[self.act] = q
        self.grip(False)
        self.mj.mj_forward(self.model, d)

    def q(self) -> np.ndarray:
        return self.data.qpos[self.qadr].copy()

    def qd(self) -> np.ndarray:
        return self.data.qvel[self.dadr].copy()

    def ee_pose(self) -> np.ndarray:
        d = self.data
        return se3.make(d.site_xmat[self.site].reshape(3, 3), d.site_xpos[self.site])

    # -- kinematics
    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_world_ee`` from Pinocchio for arm joints ``q``."""
        return self.T_world_base @ self.robot.kin.fk(q)

    def ik(self, T_world_ee: np.ndarray, q_init: np.ndarray | None = None, local: bool = False) -> np.ndarray | None:
        q0 = self.q() if q_init is None else np.asarray(q_init, float)
        c = self.robot.opts.ik
        return self.robot.kin.ik(self.T_base_world @ np.asarray(T_world_ee, float), q0,
                                 restarts=0 if local else c.restarts, iters=c.iters, damping=c.damping,
                                 pos_tol=c.pos_tol, rot_tol=np.deg2rad(c.rot_tol_deg))

    # -- commands
    def command(self, q: np.ndarray) -> None:
        self.data.ctrl[self.act] = np.clip(np.asarray(q, float), self.lower, self.upper)

    def target(self) -> np.ndarray:
        return self.data.ctrl[self.act].copy()

    def grip(self, close: bool) -> None:
        self._closed = bool(close)
        if len(self.f_act):
            self.data.ctrl[self.f_act] = self.f_closed if close else self.f_open

    @property
    def closed(self) -> bool:
        return self._closed

    def gripper_opening(self) -> float:
        return float(self.opening_scale * np.sum(self.data.qpos[self.f_qadr]) + self.opening_offset)

    # -- contacts
    def touching(self, body_id: int) -> bool:
        """Whether both fingers touch body ``body_id`` (a contact check for grasp/slip detection)."""
        return contacts.fingers_touch(self.model, self.data, self.finger_bodies, body_id)

    def arm_collides(self, q: np.ndarray, ignore_bodies: Sequence[int] = (), obstacles: Sequence = ()) -> bool:
        if obstacles and self._shapes is None:
            self._shapes = contacts.ArmShapes(self.model, self.robot_bodies, self.finger_bodies)
        return contacts.arm_collides(self.model, self.data, self.qadr, np.asarray(q, float),
                                     self.robot_bodies, self.finger_bodies, ignore_bodies, obstacles, self._shapes)
