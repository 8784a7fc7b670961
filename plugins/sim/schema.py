"""The dataclasses of the task schema (``conf/task/<name>.yaml``): one per block, each field with its
type and default. ``plugins.sim.task.load_task`` checks a task against them."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np

from plugins.sim import objects
from plugins.sim.primitives import COLORS
from plugins.sim.camera import DEFAULT_CAMERA
from registry.options import check, did_you_mean

FINAL_ACTIONS = ("set_down", "slide_in", "tilt")
RELEASES = ("open", "return")
POSE_TOLERANCES = ("xy_tol", "z_tol", "tilt_tol_deg", "yaw_tol_deg")
TOLERANCES = POSE_TOLERANCES + ("particles_inside",)

Vec3 = tuple[float, float, float]
Colour = Union[str, tuple[float, ...]]


def _colour(value, key: str) -> None:
    if isinstance(value, str):
        check(value in COLORS, key,
              f"unknown colour '{value}'{did_you_mean(value, COLORS)} (known: {', '.join(COLORS)})")
    else:
        check(len(value) in (3, 4) and all(0.0 <= c <= 1.0 for c in value), key,
              f"an RGB(A) colour is 3 or 4 values in [0, 1], got {list(value)}")


def _object(type_: str, color) -> None:
    """An object of the library, in a colour the prompter can name."""
    check(type_ in objects.BUILDERS, "type", f"unknown object type '{type_}'"
          f"{did_you_mean(type_, objects.BUILDERS)} (known: {', '.join(objects.BUILDERS)})")
    _colour(color, "color")


@dataclass(frozen=True)
class Pose:
    xyz: Vec3
    rpy: Optional[Vec3] = None
    yaw: Optional[float] = None

    def __post_init__(self):
        check(self.rpy is None or self.yaw is None, "yaw", "give rpy or yaw, not both")


@dataclass(frozen=True)
class Grasped:
    """The object the robot moves (on a free joint)."""

    name: str
    type: str
    color: Colour = "gray"
    dims: dict = field(default_factory=dict)  # the builder's shape parameters (plugins/sim/objects.py BUILDERS)
    mass: float = 0.15  # kg
    friction: float = 1.0
    condim: int = 4

    def __post_init__(self):
        _object(self.type, self.color)
        check(self.mass > 0, "mass", f"must be > 0, got {self.mass}")
        check(self.friction > 0, "friction", f"must be > 0, got {self.friction}")
        check(self.condim in (1, 3, 4, 6), "condim", f"must be 1, 3, 4 or 6, got {self.condim}")


@dataclass(frozen=True)
class Target:
    """The object the task is relative to: fixed in the videos (a mocap body the video model's failures
    may move), a free body of ``mass`` in the rollout, where a push can shift it or knock it over."""

    name: str
    type: str
    pose: Pose  # T_world_target
    color: Colour = "gray"
    dims: dict = field(default_factory=dict)
    friction: float = 1.0
    mass: float = 1.0  # kg

    def __post_init__(self):
        _object(self.type, self.color)
        check(self.friction > 0, "friction", f"must be > 0, got {self.friction}")
        check(self.mass > 0, "mass", f"must be > 0, got {self.mass}")


@dataclass(frozen=True)
class Region:
    """Initial poses of the grasped object: uniform in x, y (metres, world) and yaw (radians)."""

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float]

    def __post_init__(self):
        for k in ("x", "y", "yaw"):
            lo, hi = getattr(self, k)
            check(lo <= hi, k, f"an interval [low, high], got [{lo}, {hi}]")


@dataclass(frozen=True)
class Scenes:
    region: Region
    min_clearance: float = 0.0  # metres between the objects' footprints
    demo_seed: int = 0
    eval_seed: int = 1000

    def __post_init__(self):
        check(self.min_clearance >= 0, "min_clearance", f"must be >= 0, got {self.min_clearance}")
        check(self.demo_seed != self.eval_seed, "eval_seed", "must differ from demo_seed")


@dataclass(frozen=True)
class FinalAction:
    """``set_down`` / ``slide_in`` from ``via`` (default: the goal position) to the goal; ``tilt``: a
    rotation by ``angle_deg`` about ``axis`` through ``pivot`` (object frame), ending at the goal."""

    type: str = "set_down"
    via: Optional[Vec3] = None
    axis: Optional[Vec3] = None
    angle_deg: Optional[float] = None
    pivot: Optional[Vec3] = None

    def __post_init__(self):
        check(self.type in FINAL_ACTIONS, "type", f"unknown final action '{self.type}'"
              f"{did_you_mean(self.type, FINAL_ACTIONS)} (known: {', '.join(FINAL_ACTIONS)})")
        if self.type == "tilt":
            check(self.angle_deg is not None, "angle_deg", "required for a tilt")
            check(self.via is None, "via", "not used by a tilt (its via is the goal tilted back)")
            check(self.axis is None or np.linalg.norm(self.axis) > 0, "axis", "must not be zero")
        else:
            for k in ("axis", "angle_deg", "pivot"):
                check(getattr(self, k) is None, k, f"only a tilt has it, not a {self.type}")


@dataclass(frozen=True)
class Success:
    """Tolerances of the physical predicate (plugins/sim/success.py); an absent one is not checked, but
    at least one must be given. ``max_speed`` / ``max_ang_speed`` apply with the pose tolerances."""

    xy_tol: Optional[float] = None  # metres
    z_tol: Optional[float] = None  # metres
    tilt_tol_deg: Optional[float] = None
    yaw_tol_deg: Optional[float] = None
    particles_inside: Optional[float] = None  # fraction of the particles in the target's cavity
    max_speed: float = 0.05  # m/s: resting, not falling
    max_ang_speed: float = 1.0  # rad/s

    def __post_init__(self):
        check(any(getattr(self, k) is not None for k in TOLERANCES), "", "no tolerance given: the predicate "
              f"would pass every episode (give one of {', '.join(TOLERANCES)})")
        for k in POSE_TOLERANCES + ("max_speed", "max_ang_speed"):
            v = getattr(self, k)
            check(v is None or v > 0, k, f"must be > 0, got {v}")
        p = self.particles_inside
        check(p is None or 0 < p <= 1, "particles_inside", f"a fraction in (0, 1], got {p}")


@dataclass(frozen=True)
class Particles:
    """Free spheres inside the grasped vessel (the pour task's water), built for evaluation only."""

    count: int = 0
    radius: float = 0.007
    mass: float = 0.002
    friction: float = 0.3
    damping: float = 0.0
    color: Colour = "white"

    def __post_init__(self):
        check(self.count >= 0, "count", f"must be >= 0, got {self.count}")
        for k in ("radius", "mass", "friction"):
            check(getattr(self, k) > 0, k, f"must be > 0, got {getattr(self, k)}")
        check(self.damping >= 0, "damping", f"must be >= 0, got {self.damping}")
        _colour(self.color, "color")


@dataclass(frozen=True)
class CameraSpec:
    """The world's fixed ZED-like camera: position, the point it looks at, vertical field of view."""

    pos: Vec3 = tuple(DEFAULT_CAMERA["pos"])
    lookat: Vec3 = tuple(DEFAULT_CAMERA["lookat"])
    fovy: float = DEFAULT_CAMERA["fovy"]  # degrees

    def __post_init__(self):
        check(0 < self.fovy < 180, "fovy", f"must be in (0, 180) degrees, got {self.fovy}")
        check(np.linalg.norm(np.subtract(self.lookat, self.pos)[:2]) > 0, "lookat",
              "must not be straight above or below pos")


@dataclass(frozen=True)
class Task:
    name: str
    prompt: str  # the user's sentence, "<verb> the <object> <preposition> the <target>"
    grasp: Grasped
    target: Target
    scenes: Scenes
    goal: Pose  # T_target_grasp when the task is done
    success: Optional[Success] = None  # required to judge an episode (load_task's require_success)
    final_action: FinalAction = field(default_factory=FinalAction)
    release: str = "open"  # open: let go in place; return: carry the object back to its start, then let go
    dwell: float = 0.0  # seconds held at the end of the motion before the retract
    particles: Particles = field(default_factory=Particles)
    camera: CameraSpec = field(default_factory=CameraSpec)
    demo_tol_m: Optional[float] = None  # the filter: how far from the others' consensus a demo may end (None: filter.final_tol_m)

    def __post_init__(self):
        check(bool(self.name.strip()), "name", "must not be empty")
        check(self.demo_tol_m is None or self.demo_tol_m > 0, "demo_tol_m", f"must be > 0 (metres), got {self.demo_tol_m}")
        check(bool(self.prompt.strip()), "prompt", "must not be empty")
        check(self.release in RELEASES, "release", f"unknown release '{self.release}'"
              f"{did_you_mean(self.release, RELEASES)} (known: {', '.join(RELEASES)})")
        check(self.dwell >= 0, "dwell", f"must be >= 0, got {self.dwell}")
        check(self.success is None or self.success.particles_inside is None or self.particles.count > 0,
              "success.particles_inside",
              "needs water to count: particles.count > 0")
