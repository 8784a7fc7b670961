"""The options of ``UrdfRobot``: every key of ``conf/robot/<name>.yaml`` (but ``name``), typed, with the
defaults the code falls back to when a YAML leaves a key out.

``description``, ``ee_frame``, ``arm_joints`` and ``home`` have no usable default: a YAML must give them
(``__post_init__`` says which one is missing or inconsistent, in one line naming the key).
Per-joint values (``arm.kp`` ...) are one number for every joint or a list with one per joint.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Union

from registry.options import check

PerJoint = Union[float, tuple[float, ...]]


@dataclass(frozen=True)
class Pose:
    """``{xyz: [..], rpy: [..]}`` (metres; radians, extrinsic x-y-z as in URDF)."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


PoseSpec = Union[Pose, tuple[float, ...], None]  # a Pose, or a 6-list xyz + rpy; None = identity


def pose_spec(p: PoseSpec):
    """The option as ``registry.se3.from_spec`` takes it."""
    return {"xyz": p.xyz, "rpy": p.rpy} if isinstance(p, Pose) else p


@dataclass(frozen=True)
class ArmOptions:
    kp: PerJoint = 3000.0  # position actuator gain (N m / rad)
    kv: PerJoint = 0.0  # actuator velocity gain (N m s / rad); 0 = none
    damping: PerJoint = 100.0  # joint damping (N m s / rad)
    armature: PerJoint = 0.1
    gravcomp: bool = True  # gravcomp = 1 on every robot body
    self_collision: bool = False  # robot geoms collide with each other (else with the world only)
    rgba: tuple[float, ...] | None = None  # colour of every robot geom (None: the URDF's)


@dataclass(frozen=True)
class IkOptions:
    restarts: int = 8  # random restarts after the one from q_init (seeded per call by ``seed``)
    iters: int = 150
    damping: float = 1.0e-4
    pos_tol: float = 0.005  # m
    rot_tol_deg: float = 3.0
    seed: int = 0

    def __post_init__(self):
        check(self.restarts >= 0, "restarts", "must be >= 0")
        check(self.iters > 0, "iters", "must be > 0")
        check(self.pos_tol > 0 and self.rot_tol_deg > 0, "pos_tol", "tolerances must be > 0")


@dataclass(frozen=True)
class AddedGripper:
    """A parallel-jaw gripper of boxes built on ``ee_frame`` (for URDFs without a hand)."""

    palm: tuple[float, float, float] = (0.03, 0.06, 0.02)  # half sizes (m)
    finger: tuple[float, float, float] = (0.01, 0.006, 0.025)  # half sizes of each finger box
    mass: float = 0.3  # palm + fingers (kg)
    tip: float | None = None  # fingertips this far beyond the grasp origin (None: finger half length)


@dataclass(frozen=True)
class GripperOptions:
    joints: tuple[str, ...] = ()  # the URDF's finger joints (none with ``add``)
    add: AddedGripper | None = None
    couple: bool = False  # one actuator + a joint equality (true) or one actuator per finger (false)
    centred: bool = False  # with one actuator per finger, a joint equality keeps the two symmetric
    open: PerJoint = 0.04  # finger joint targets (m) fully open / closed, per finger joint
    closed: PerJoint = 0.0
    kp: float = 2500.0
    force: float = 60.0  # N per finger, actuator force limit
    damping: float = 5.0
    armature: float = 0.5
    solref: tuple[float, ...] | None = None  # pad contacts
    solimp: tuple[float, ...] | None = None
    friction: tuple[float, ...] = (1.5, 0.02, 0.002)
    condim: int = 4
    priority: int = 1
    rgba: tuple[float, ...] | None = None
    max_opening: float = 0.08  # m between the fingers fully open
    min_width: float = 0.005
    opening_scale: float = 1.0  # opening = scale * sum(finger joints) + offset
    opening_offset: float = 0.0
    spheres: tuple[tuple[float, float, float, float], ...] = ()  # [x, y, z, r] in the grasp frame
    padding: float = 0.0  # m added to every sphere against the grasped object in the grasp filter (MoveIt's link padding)

    def __post_init__(self):
        check(self.max_opening > 0, "max_opening", "must be > 0")
        check(self.padding >= 0, "padding", f"must be >= 0, got {self.padding}")
        check(not (self.add and self.joints), "joints", "give either the URDF's finger joints or add, not both")


@dataclass(frozen=True)
class UrdfRobotOptions:
    label: str = "robot"  # report name and MuJoCo name prefix ``<label>/``
    description: str = ""  # URDF: absolute, or relative to example-robot-data's share folder
    ee_frame: str = ""  # the URDF frame (a link) the hand sits on
    grasp_offset: PoseSpec = None  # the grasp frame in ee_frame
    base: PoseSpec = None  # T_world_base when the scene passes none
    arm_joints: tuple[str, ...] = ()
    home: tuple[float, ...] = ()
    visuals: bool = False  # keep the URDF's visual meshes (converted when needed); else collision is drawn
    arm: ArmOptions = ArmOptions()
    ik: IkOptions = IkOptions()
    gripper: GripperOptions = GripperOptions()

    def __post_init__(self):
        check(bool(self.description), "description", "required: the robot's URDF file")
        from plugins.robot.description import locate  # the file is there (checked when options are parsed)

        locate(self.description, "description")
        check(bool(self.ee_frame), "ee_frame", "required: the URDF link the hand sits on")
        check(len(self.arm_joints) > 0, "arm_joints", "required: the arm's joint names")
        n = len(self.arm_joints)
        check(len(self.home) == n, "home", f"{len(self.home)} values for {n} arm joints")
        for key in ("kp", "kv", "damping", "armature"):
            v = getattr(self.arm, key)
            if isinstance(v, tuple):
                check(len(v) == n, f"arm.{key}", f"{len(v)} values for {n} arm joints")
        nf = 2 if self.gripper.add else len(self.gripper.joints)
        for key in ("open", "closed"):
            v = getattr(self.gripper, key)
            if isinstance(v, tuple):
                check(len(v) == nf, f"gripper.{key}", f"{len(v)} values for {nf} finger joints")
