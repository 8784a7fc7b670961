"""Building blocks of the object library (plugins/sim/objects.py): the basic colours, the convex
``Part`` every object is made of, and the rotations and bars the builders place parts with.

Frames: a part's ``pos`` and ``R`` are in its object's frame (origin at the centre of the footprint on
the table, z up).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from registry.options import did_you_mean

# The seed's basic colours as RGBA, chosen so the shared palette namer (plugins.common.palette) names
# each rendered colour back correctly under the world's lighting.
COLORS: dict[str, tuple[float, float, float, float]] = {
    "red": (0.85, 0.10, 0.10, 1.0),
    "orange": (0.95, 0.50, 0.10, 1.0),
    "yellow": (0.95, 0.85, 0.10, 1.0),
    "green": (0.15, 0.75, 0.20, 1.0),
    "blue": (0.10, 0.35, 0.90, 1.0),
    "purple": (0.60, 0.20, 0.85, 1.0),
    "pink": (0.95, 0.35, 0.65, 1.0),
    "white": (0.92, 0.92, 0.92, 1.0),
    "gray": (0.50, 0.50, 0.50, 1.0),
    "brown": (0.40, 0.22, 0.08, 1.0),
    "black": (0.05, 0.05, 0.05, 1.0),
}


def rgba(color: str | tuple | list) -> np.ndarray:
    """RGBA (float, 0..1) of a basic colour name, or of an explicit 3/4-tuple."""
    if isinstance(color, str):
        if color not in COLORS:
            raise ValueError(f"unknown colour '{color}'{did_you_mean(color, COLORS)} (known: {', '.join(COLORS)})")
        return np.array(COLORS[color], dtype=float)
    c = np.asarray(color, dtype=float)
    return np.append(c, 1.0) if c.size == 3 else c


@dataclass
class Part:
    """One convex collision/visual primitive in the object frame.

    ``kind``: "box" (size = half extents x, y, z) or "cylinder" (size = radius, half height), axis z.
    """

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    R: np.ndarray = field(default_factory=lambda: np.eye(3))

    @property
    def quat_wxyz(self) -> np.ndarray:
        x, y, z, w = Rotation.from_matrix(self.R).as_quat()
        return np.array([w, x, y, z])

    @property
    def volume(self) -> float:
        if self.kind == "box":
            return 8.0 * float(np.prod(self.size))
        if self.kind == "cylinder":
            return float(np.pi * self.size[0] ** 2 * 2 * self.size[1])
        raise ValueError(self.kind)

    def trimesh(self) -> trimesh.Trimesh:
        if self.kind == "box":
            m = trimesh.creation.box(extents=2 * np.asarray(self.size, dtype=float))
        elif self.kind == "cylinder":
            m = trimesh.creation.cylinder(radius=self.size[0], height=2 * self.size[1], sections=32)
        else:
            raise ValueError(self.kind)
        T = np.eye(4)
        T[:3, :3] = self.R
        T[:3, 3] = self.pos
        m.apply_transform(T)
        return m


def rot_z(a: float) -> np.ndarray:
    """Rotation by ``a`` radians about z."""
    return Rotation.from_euler("z", a).as_matrix()


def rot_y(a: float) -> np.ndarray:
    """Rotation by ``a`` radians about y."""
    return Rotation.from_euler("y", a).as_matrix()


def bar(p0, p1, width: float, thick: float) -> Part:
    """A straight bar of square-ish section from p0 to p1 (both in the x-y plane at z = thick / 2)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    L = float(np.hypot(*d))
    c = (p0 + p1) / 2
    return Part("box", ((L + width) / 2, width / 2, thick / 2), (float(c[0]), float(c[1]), thick / 2),
                rot_z(float(np.arctan2(d[1], d[0]))))
