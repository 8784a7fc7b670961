"""A robot arm from a URDF of ``example-robot-data``, driven entirely by its YAML (``conf/robot/*.yaml``).

One class serves every arm: the YAML names the description file, the arm joints, the end-effector frame
and the grasp offset, the home pose, the gains and the gripper. MuJoCo loads the same URDF as Pinocchio
(after ``package://`` paths are rewritten to files and the ``.dae`` visuals are dropped: the STL collision
meshes are drawn instead), gets position actuators, gravity compensation and finger friction in MjSpec,
and is attached to the scene at ``T_world_base`` under the prefix ``<label>/``. Pinocchio solves IK on the
arm joints (fingers locked open) in the robot's base frame; the handle maps it to the world.

The grasp frame (``T_world_ee`` of the contract): origin between the fingertips, z along the approach
direction, y along the finger closing axis. It is ``grasp_offset`` in ``ee_frame``.

A URDF without a moving gripper (the UR5) can get one from ``gripper.add`` (see ``_add_parallel_jaw``):
a box palm and two prismatic box fingers on ``ee_frame``, built in MjSpec only; Pinocchio needs no
fingers (they would be locked for IK anyway), only the grasp frame, which ``grasp_offset`` gives.
"""
from __future__ import annotations

import importlib.metadata
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from registry import se3
from registry.contracts import RobotHandle, RobotPlugin


# ----------------------------------------------------------------------------------------------- helpers
def _plain(x: Any) -> Any:
    """OmegaConf containers (or any mapping/sequence) to plain dicts/lists."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(x, (DictConfig, ListConfig)):
            return OmegaConf.to_container(x, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    if isinstance(x, Mapping):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, Sequence) and not isinstance(x, (str, bytes)):
        return [_plain(v) for v in x]
    return x


def share_dir() -> str:
    """The ``share`` folder of example-robot-data (where ``package://`` paths point)."""
    return str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share"))


def pose_from(cfg: Mapping | Sequence | None) -> np.ndarray:
    """``{xyz: [..], rpy: [..]}`` (or a 6-list xyz+rpy, or a 4x4) to a 4 x 4 pose."""
    if cfg is None:
        return np.eye(4)
    if isinstance(cfg, np.ndarray) and cfg.shape == (4, 4):
        return cfg.astype(float)
    if isinstance(cfg, Mapping):
        xyz = cfg.get("xyz", [0.0, 0.0, 0.0])
        rpy = cfg.get("rpy", [0.0, 0.0, 0.0])
    else:
        vals = list(cfg)
        xyz, rpy = vals[:3], vals[3:6] if len(vals) >= 6 else [0.0, 0.0, 0.0]
    return se3.make(Rotation.from_euler("xyz", rpy), xyz)


def _urdf_root_link(root: ET.Element) -> str:
    links = [l.get("name") for l in root.findall("link")]
    children = {j.find("child").get("link") for j in root.findall("joint") if j.find("child") is not None}
    roots = [l for l in links if l not in children]
    return roots[0]


def _mujoco_urdf_text(path: str) -> tuple[str, str]:
    """URDF text MuJoCo can load (absolute mesh paths, no .dae visuals) and the root link MuJoCo keeps."""
    share = share_dir()
    base = os.path.dirname(path)
    root = ET.parse(path).getroot()
    for link in root.findall("link"):
        for vis in link.findall("visual"):  # MuJoCo cannot read .dae: collision meshes are drawn instead
            link.remove(vis)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            fn = os.path.join(share, fn[len("package://"):])
        elif fn.startswith("file://"):
            fn = fn[len("file://"):]
        elif not os.path.isabs(fn):
            fn = os.path.join(base, fn)
        mesh.set("filename", fn)
    for old in root.findall("mujoco"):
        root.remove(old)
    mj = ET.Element("mujoco")
    ET.SubElement(mj, "compiler", {"discardvisual": "false", "fusestatic": "false", "strippath": "false"})
    root.insert(0, mj)
    # A root link named "world" (the UR URDFs) is MuJoCo's world body: its child becomes the root.
    root_link = _urdf_root_link(root)
    if root_link == "world":
        for j in root.findall("joint"):
            if j.find("parent").get("link") == "world":
                root_link = j.find("child").get("link")
                break
    return ET.tostring(root, encoding="unicode"), root_link


# ----------------------------------------------------------------------------------------------- kinematics
class ArmKinematics:
    """Pinocchio model of the arm joints (all other joints locked at ``q_lock``) with a grasp frame."""

    def __init__(self, urdf_path: str, arm_joints: list[str], ee_frame: str, T_ee_grasp: np.ndarray,
                 q_lock: dict[str, float], seed: int = 0):
        import pinocchio as pin

        self.pin = pin
        full = pin.buildModelFromUrdf(urdf_path)
        q_ref = pin.neutral(full)
        lock = []
        for jid in range(1, full.njoints):
            name = full.names[jid]
            if name in arm_joints:
                continue
            lock.append(jid)
            if name in q_lock and full.joints[jid].nq == 1:
                q_ref[full.joints[jid].idx_q] = q_lock[name]
        missing = [j for j in arm_joints if not full.existJointName(j)]
        if missing:
            raise ValueError(f"arm joints not in {urdf_path}: {missing}")
        model = pin.buildReducedModel(full, lock, q_ref) if lock else full
        if not model.existFrame(ee_frame):
            raise ValueError(f"ee_frame '{ee_frame}' not in {urdf_path}")
        fid = model.getFrameId(ee_frame)
        parent = model.frames[fid]
        placement = parent.placement * pin.SE3(T_ee_grasp[:3, :3].copy(), T_ee_grasp[:3, 3].copy())
        self.fid = model.addFrame(
            pin.Frame("marionette_grasp", parent.parentJoint, fid, placement, pin.FrameType.OP_FRAME)
        )
        self.model = model
        self.data = model.createData()
        # arm joint order of the YAML -> index in the reduced q
        self.idx = np.array([model.joints[model.getJointId(j)].idx_q for j in arm_joints])
        self.lower = model.lowerPositionLimit[self.idx].copy()
        self.upper = model.upperPositionLimit[self.idx].copy()
        self.rng = np.random.default_rng(seed)

    def _full_q(self, q: np.ndarray) -> np.ndarray:
        out = self.pin.neutral(self.model)
        out[self.idx] = q
        return out

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_base_grasp`` for arm joints ``q``."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, self._full_q(np.asarray(q, float)))
        return self.data.oMf[self.fid].homogeneous.copy()

    def frame_pose(self, name: str, q: np.ndarray | None = None) -> np.ndarray:
        """Pose of any URDF frame in the base (universe) frame at arm joints ``q`` (default zeros)."""
        pin = self.pin
        q = np.zeros(len(self.idx)) if q is None else np.asarray(q, float)
        pin.framesForwardKinematics(self.model, self.data, self._full_q(q))
        return self.data.oMf[self.model.getFrameId(name)].homogeneous.copy()

    def _clik(self, T_goal, q0, iters, damping, pos_tol, rot_tol):
        pin = self.pin
        goal = pin.SE3(T_goal[:3, :3].copy(), T_goal[:3, 3].copy())
        q = np.clip(q0, self.lower, self.upper)
        for _ in range(iters):
            qf = self._full_q(q)
            pin.framesForwardKinematics(self.model, self.data, qf)
            err = pin.log6(self.data.oMf[self.fid].actInv(goal)).vector
            if np.linalg.norm(err[:3]) < pos_tol and np.linalg.norm(err[3:]) < rot_tol:
                return q, True
            J = pin.computeFrameJacobian(self.model, self.data, qf, self.fid, pin.LOCAL)[:, self.idx]
            lam = damping + 0.1 * float(np.linalg.norm(err)) ** 2
            dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), err)
            n = np.linalg.norm(dq)
            if n > 0.5:
                dq *= 0.5 / n
            q = np.clip(q + dq, self.lower, self.upper)
        return q, False

    def ik(self, T_base_goal: np.ndarray, q_init: np.ndarray, restarts: int = 8, iters: int = 150,
           damping: float = 1e-4, pos_tol: float = 0.005, rot_tol: float = np.deg2rad(3.0)) -> np.ndarray | None:
        """Damped least-squares CLIK from ``q_init``, then from random seeds; None above tolerance."""
        seeds = [np.asarray(q_init, float)]
        for _ in range(restarts):
            lo = np.maximum(self.lower, -np.pi)
            hi = np.minimum(self.upper, np.pi)
            seeds.append(self.rng.uniform(lo, hi))
        for s in seeds:
            # converge well below the acceptance tolerance, then accept within it
            q, ok = self._clik(T_base_goal, s, iters, damping, 1e-4, 1e-3)
            dt, dr = se3.distance(self.fk(q), T_base_goal)
            if ok or (dt <= pos_tol and dr <= rot_tol):
                return q
        return None


# ----------------------------------------------------------------------------------------------- plugin
class UrdfRobot(RobotPlugin):
    """Any URDF arm of example-robot-data, configured by ``conf/robot/<name>.yaml``."""

    version = "1"

    def __init__(self, **options: Any):
        options = _plain(options)
        super().__init__(**options)
        self.label: str = options.get("label", "robot")
        desc = options.get("description")
        path = desc if desc and os.path.isabs(desc) else os.path.join(share_dir(), desc or "")
        if not desc or not os.path.isfile(path):
            raise FileNotFoundError(f"robot '{self.label}': description file not found: {path}")
        self.urdf_path = path
        self.prefix = f"{self.label}/"
        self.ee_frame: str = options["ee_frame"]
        self.T_ee_grasp = pose_from(options.get("grasp_offset"))
        self.arm_joints: list[str] = list(options["arm_joints"])
        self.home_q = np.asarray(options["home"], dtype=float)
        if len(self.home_q) != len(self.arm_joints):
            raise ValueError(f"robot '{self.label}': home has {len(self.home_q)} values for "
                             f"{len(self.arm_joints)} arm joints")
        self.T_world_base_default = pose_from(options.get("base"))
        self.arm_cfg: dict = dict(options.get("arm", {}))
        self.ik_cfg: dict = dict(options.get("ik", {}))
        g = dict(options.get("gripper", {}))
        self.gripper_cfg = g
        self.finger_joints: list[str] = list(g.get("joints", []))
        if g.get("add"):
            self.finger_joints = [f"{self.label}_finger_left", f"{self.label}_finger_right"]
        self.max_opening = float(g.get("max_opening", 0.08))
        q_open = g.get("open", 0.04)
        self.q_open = [float(v) for v in (q_open if isinstance(q_open, list) else [q_open] * len(self.finger_joints))]
        q_closed = g.get("closed", 0.0)
        self.q_closed = [float(v) for v in
                         (q_closed if isinstance(q_closed, list) else [q_closed] * len(self.finger_joints))]
        self.kin = ArmKinematics(
            self.urdf_path, self.arm_joints, self.ee_frame, self.T_ee_grasp,
            dict(zip(self.finger_joints, self.q_open)), seed=int(self.ik_cfg.get("seed", 0)),
        )

    # -- what the grasp planner needs to know about the hand
    @property
    def gripper(self) -> dict:
        return {
            "spheres": np.asarray(self.gripper_cfg.get("spheres", []), dtype=float).reshape(-1, 4),
            "max_opening": self.max_opening,
            "min_width": float(self.gripper_cfg.get("min_width", 0.005)),
            "label": self.label,
        }

    # -- MuJoCo
    def build_spec(self):
        """The robot alone as an ``MjSpec`` (arm, gripper, actuators, grasp site), base at the origin."""
        import mujoco

        text, root_link = _mujoco_urdf_text(self.urdf_path)
        child = mujoco.MjSpec.from_string(text)
        self.root_link = root_link
        a = self.arm_cfg
        n = len(self.arm_joints)

        def per_joint(key, default):
            v = a.get(key, default)
            return list(v) if isinstance(v, list) else [v] * n

        kp, kv = per_joint("kp", 3000.0), per_joint("kv", 0.0)
        damping, armature = per_joint("damping", 100.0), per_joint("armature", 0.1)

        if self.gripper_cfg.get("add"):
            _add_parallel_jaw(child, self.ee_frame, self.T_ee_grasp, self.finger_joints, self.gripper_cfg)

        # gravity compensation on every robot body; optional self-collision off
        self_coll = bool(a.get("self_collision", False))
        for body in child.bodies:
            if body.name == "world":
                continue
            if a.get("gravcomp", True):
                body.gravcomp = 1.0
        for geom in child.geoms:
            if not self_coll:
                geom.contype, geom.conaffinity = 2, 1  # robot-robot: no contact; robot-world: contact
            if a.get("rgba") is not None:
                geom.rgba = a["rgba"]

        for i, jn in enumerate(self.arm_joints):
            j = child.joint(jn)
            if j is None:
                raise ValueError(f"robot '{self.label}': arm joint '{jn}' not in the MuJoCo model")
            j.damping = [damping[i], 0.0, 0.0] if np.ndim(j.damping) else damping[i]
            j.armature = armature[i]
            act = child.add_actuator()
            act.name = f"act_{jn}"
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.target = jn
            act.set_to_position(kp=float(kp[i]), kv=float(kv[i]) if kv[i] > 0 else -1)
            act.ctrllimited = 1
            act.ctrlrange = list(j.range)

        # fingers: friction for holding by contact, position actuators with a force limit
        g = self.gripper_cfg
        # couple: true keeps (or adds) a joint equality finger2 = finger1 and drives finger1 only;
        # false drives every finger with its own actuator (each pushes with ``force``) and drops the
        # URDF's mimic equalities, whose softness on light fingers lets the pads pass through thin walls.
        fingers = set(self.finger_joints)
        joint_eqs = [e for e in child.equalities if e.type == mujoco.mjtEq.mjEQ_JOINT
                     and (e.name1 in fingers or e.name2 in fingers)]
        if g.get("couple", False):
            slaved = {e.name1 for e in joint_eqs}
            if len(self.finger_joints) == 2 and not slaved:
                e = child.add_equality()
                e.type = mujoco.mjtEq.mjEQ_JOINT
                e.name1, e.name2 = self.finger_joints[1], self.finger_joints[0]
                slaved = {self.finger_joints[1]}
        else:
            for e in joint_eqs:
                child.delete(e)
            slaved = set()
        finger_bodies = set()
        for i, fj in enumerate(self.finger_joints):
            j = child.joint(fj)
            if j is None:
                raise ValueError(f"robot '{self.label}': finger joint '{fj}' not in the MuJoCo model")
            j.damping = [g.get("damping", 5.0), 0.0, 0.0] if np.ndim(j.damping) else g.get("damping", 5.0)
            j.armature = g.get("armature", 0.5)  # reflected inertia of the finger drive
            finger_bodies.add(j.parent.name)
            if fj in slaved:
                continue
            act = child.add_actuator()
            act.name = f"act_{fj}"
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.target = fj
            act.set_to_position(kp=float(g.get("kp", 2500.0)))
            lo, hi = sorted([self.q_open[i], self.q_closed[i]])
            act.ctrllimited = 1
            act.ctrlrange = [lo, hi]
            act.forcelimited = 1
            f = float(g.get("force", 60.0))
            act.forcerange = [-f, f]
        for geom in child.geoms:
            if geom.parent is not None and geom.parent.name in finger_bodies:
                geom.friction = list(g.get("friction", [1.5, 0.02, 0.002]))
                geom.condim = int(g.get("condim", 4))
                geom.priority = int(g.get("priority", 1))  # the pads' friction and solref win
                if g.get("solref") is not None:
                    geom.solref = list(g["solref"])
                if g.get("solimp") is not None:
                    geom.solimp = list(g["solimp"])
                if g.get("rgba") is not None:
                    geom.rgba = g["rgba"]

        ee = child.body(self.ee_frame)
        if ee is None:
            raise ValueError(f"robot '{self.label}': ee_frame '{self.ee_frame}' is not a link")
        site = ee.add_site()
        site.name = "grasp"
        site.pos, site.quat = se3.T_to_mj(self.T_ee_grasp)
        site.size = [0.005, 0.005, 0.005]
        site.group = 4
        return child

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
    """One ``UrdfRobot`` inside a compiled scene."""

    def __init__(self, robot: UrdfRobot, model, data):
        import mujoco

        self.mj = mujoco
        self.robot = robot
        self.model, self.data = model, data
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
        self.opening_scale = float(robot.gripper_cfg.get("opening_scale", 1.0))
        self.opening_offset = float(robot.gripper_cfg.get("opening_offset", 0.0))
        self.site = model.site(p + "grasp").id
        self.root_body = model.body(p + robot.root_link).id
        self.finger_bodies = sorted({model.jnt_bodyid[j] for j in fid})
        scratch = mujoco.MjData(model)
        mujoco.mj_kinematics(model, scratch)
        T_world_root = se3.make(scratch.xmat[self.root_body].reshape(3, 3), scratch.xpos[self.root_body])
        # Pinocchio's base is the URDF root; MuJoCo's root body may sit below a fixed joint of it ("world")
        self.T_world_base = T_world_root @ se3.inv(robot.kin.frame_pose(robot.root_link))
        self.T_base_world = se3.inv(self.T_world_base)
        self._closed = False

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

    def ik(self, T_world_ee: np.ndarray, q_init: np.ndarray | None = None) -> np.ndarray | None:
        q0 = self.q() if q_init is None else np.asarray(q_init, float)
        c = self.robot.ik_cfg
        return self.robot.kin.ik(
            self.T_base_world @ np.asarray(T_world_ee, float), q0,
            restarts=int(c.get("restarts", 8)), iters=int(c.get("iters", 150)),
            damping=float(c.get("damping", 1e-4)), pos_tol=float(c.get("pos_tol", 0.005)),
            rot_tol=np.deg2rad(float(c.get("rot_tol_deg", 3.0))),
        )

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

    def touching(self, body_id: int) -> bool:
        """Whether both fingers touch body ``body_id`` (a contact check for grasp/slip detection)."""
        m, d = self.model, self.data
        hit = set()
        for c in d.contact[: d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            for fb in self.finger_bodies:
                if (b1 == fb and b2 == body_id) or (b2 == fb and b1 == body_id):
                    hit.add(fb)
        return len(hit) == len(self.finger_bodies) and len(hit) > 0


# ----------------------------------------------------------------------------------------------- add-on gripper
def _add_parallel_jaw(child, ee_frame: str, T_ee_grasp: np.ndarray, names: list[str], g: dict) -> None:
    """Build a two-finger prismatic gripper from boxes on ``ee_frame`` (for URDFs without a hand).

    ``g["add"]``: ``palm: [sx, sy, sz]`` (half sizes, box centred on the grasp z axis, its far face
    ``finger_length`` behind the grasp origin), ``finger: [sx, sy, sz]`` half sizes of each finger box,
    ``mass`` of palm and fingers, ``tip``: how far the fingertips reach beyond the grasp origin (default
    ``finger`` z: the pads' centre is the origin; small values pinch thin objects lying on a table).
    Fingers slide along the grasp y axis; joint value = half opening.
    """
    import mujoco

    add = g["add"]
    ee = child.body(ee_frame)
    R = T_ee_grasp[:3, :3]
    fx, fy, fz = add.get("finger", [0.01, 0.006, 0.025])
    px, py, pz = add.get("palm", [0.03, 0.06, 0.02])
    mass = float(add.get("mass", 0.3))
    tip = float(add.get("tip", fz))
    # palm box: centred on the approach axis, its front face at the fingers' back end (z_grasp = tip - 2 fz)
    palm_c = T_ee_grasp @ np.array([0.0, 0.0, tip - 2 * fz - pz, 1.0])
    palm = ee.add_body()
    palm.name = "gripper_palm"
    palm.pos, palm.quat = palm_c[:3], se3.T_to_mj(T_ee_grasp)[1]
    palm.mass = mass * 0.7
    palm.inertia = [1e-4, 1e-4, 1e-4]
    palm.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[px, py, pz], rgba=[0.2, 0.2, 0.2, 1])
    qo = float(g.get("open", 0.04))
    for side, name in zip((1.0, -1.0), names):
        f = palm.add_body()
        f.name = name + "_link"
        f.pos = [0.0, 0.0, pz]  # finger bodies at the palm's front face
        f.mass = mass * 0.15
        f.inertia = [1e-5, 1e-5, 1e-5]
        j = f.add_joint()
        j.name = name
        j.type = mujoco.mjtJoint.mjJNT_SLIDE
        j.axis = [0.0, side, 0.0]
        j.range = [0.0, max(qo, float(g.get("max_opening", 0.08)) / 2)]
        # box inner face at y = side * q at q = 0 (touching the axis)
        f.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[fx, fy, fz], pos=[0.0, side * fy, fz],
                   rgba=[0.3, 0.3, 0.3, 1])
