"""The open vessels of the object library (mug, teacup, pitcher, bowl): their shape defaults, builders,
string anchors and cavity test. The builders, the cavity test and the water filling
(plugins/sim/particles.py) all read a vessel's shape from ``vessel_dims``.
"""
from __future__ import annotations

import numpy as np

from plugins.sim.primitives import Part, rot_y, rot_z

# open vessels' shape defaults
_VESSEL_DEFAULTS = {
    "mug": {"radius": 0.032, "height": 0.09, "wall": 0.006},
    "bowl": {"radius": 0.07, "bottom": 0.05, "height": 0.05, "wall": 0.006},
}
_VESSEL_KIND = {"mug": "mug", "teacup": "mug", "pitcher": "mug", "bowl": "bowl"}


def vessel_dims(obj: dict) -> dict[str, float]:
    """radius (outer, at the rim), bottom (outer, at the base), height and wall of an open vessel."""
    kind = obj["type"]
    if kind not in _VESSEL_KIND:
        raise ValueError(f"object type '{kind}' has no cavity; vessels: {', '.join(_VESSEL_KIND)}")
    d = dict(_VESSEL_DEFAULTS[_VESSEL_KIND[kind]], **(obj.get("dims") or {}))
    d.setdefault("bottom", d["radius"])
    return {k: float(d[k]) for k in ("radius", "bottom", "height", "wall")}


def build_mug(dims: dict) -> list[Part]:
    """Hollow cylinder (a ring of wall boxes reaching the table) + bottom disc + a handle along +x.

    dims: radius (outer), height, wall (thickness), handle (reach of the handle beyond the wall; 0: none),
    optional segments (wall boxes, default 14)."""
    v = vessel_dims({"type": "mug", "dims": dims})
    r, h, w = v["radius"], v["height"], v["wall"]
    reach = float(dims.get("handle", 0.035))
    n = int(dims.get("segments", 14))
    parts: list[Part] = []
    rc = r - w / 2
    half_t = r * np.tan(np.pi / n)  # tangential half length: neighbours meet at the outer radius
    for i in range(n):
        a = (i + 0.5) * 2 * np.pi / n  # offset so no wall box sits exactly where the handle joins
        parts.append(Part("box", (w / 2, half_t, h / 2), (rc * np.cos(a), rc * np.sin(a), h / 2), rot_z(a)))
    parts.append(Part("cylinder", (r - w * 0.9, w / 2), (0.0, 0.0, w / 2)))  # bottom
    if reach <= 0:
        return parts
    # handle: two arms from the wall and a vertical grip, in the x-z plane
    t = 0.008  # bar thickness
    half_y = 0.006
    x0 = r - w / 2
    x1 = r + reach
    z_lo, z_hi = 0.22 * h, 0.82 * h
    arm_half_x = (x1 - x0) / 2
    for z in (z_lo, z_hi):
        parts.append(Part("box", (arm_half_x, half_y, t / 2), ((x0 + x1) / 2, 0.0, z)))
    parts.append(Part("box", (t / 2, half_y, (z_hi - z_lo) / 2 + t / 2), (x1 - t / 2, 0.0, (z_lo + z_hi) / 2)))
    return parts


def build_bowl(dims: dict) -> list[Part]:
    """An open bowl: a ring of wall boxes flaring outwards from a bottom disc.

    dims: radius (outer, at the rim), bottom (outer radius at the base), height, wall, segments."""
    v = vessel_dims({"type": "bowl", "dims": dims})
    rt, rb, h, w = v["radius"], v["bottom"], v["height"], v["wall"]
    n = int(dims.get("segments", 16))
    flare = float(np.arctan2(rt - rb, h))  # wall tilt from the vertical
    slant = float(np.hypot(rt - rb, h))
    parts: list[Part] = []
    rmid = (rt + rb) / 2 - w / 2 * np.cos(flare)
    half_t = rt * np.tan(np.pi / n)
    for i in range(n):
        a = (i + 0.5) * 2 * np.pi / n
        R = rot_z(a) @ rot_y(flare)  # box x = radial; tilt its top outwards
        z = h / 2 + w / 2 * np.sin(flare)  # the box's lower inner edge on the table, not below it
        parts.append(Part("box", (w / 2, half_t, slant / 2), (rmid * np.cos(a), rmid * np.sin(a), z), R))
    parts.append(Part("cylinder", (rb - w * 0.9, w / 2), (0.0, 0.0, w / 2)))
    return parts


def mug_anchors(dims: dict, n: int) -> np.ndarray:
    """``n`` string attachment points on a mug's rim (n x 3, object frame)."""
    r = float(dims.get("radius", 0.032)) - float(dims.get("wall", 0.006)) / 2
    h = float(dims.get("height", 0.09))
    a = np.pi / 2 + 2 * np.pi * (np.arange(n) + 0.5) / n
    return np.stack([r * np.cos(a), r * np.sin(a), np.full(n, h)], axis=1)


def inside(obj: dict, points: np.ndarray) -> np.ndarray:
    """Which points (N x 3, in the object frame) lie inside an open vessel's cavity (below the rim,
    within the walls); the pour task counts its water particles with this."""
    v = vessel_dims(obj)
    p = np.atleast_2d(np.asarray(points, float))
    r_in = v["bottom"] + (v["radius"] - v["bottom"]) * np.clip(p[:, 2] / v["height"], 0.0, 1.0) - v["wall"]
    return (np.hypot(p[:, 0], p[:, 1]) < r_in) & (p[:, 2] > 0.0) & (p[:, 2] < v["height"])
