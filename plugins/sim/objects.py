"""Procedural object library of the embedded world.

An object is a list of CONVEX ``Part`` s in the object frame, so MuJoCo collides with each part
exactly (a hollow mug is a ring of wall boxes, not one convex hull). The same parts give the visual
mesh (one trimesh per object, the union of the part meshes), used for rendering checks, the hidden
truth and ``mesh=sim``.

Adding a type: write ``def _build_<type>(dims) -> list[Part]`` and register it in ``BUILDERS``
(optionally an anchor function in ``ANCHORS`` for the puppet strings).

Frames: every object's origin sits at the centre of its footprint on the table, z up.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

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


def _rz(a: float) -> np.ndarray:
    return Rotation.from_euler("z", a).as_matrix()


# ----------------------------------------------------------------------------------------- builders
# open vessels' shape defaults (builders, cavity test and the water filling all read them from here)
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


def _build_mug(dims: dict) -> list[Part]:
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
        parts.append(Part("box", (w / 2, half_t, h / 2), (rc * np.cos(a), rc * np.sin(a), h / 2), _rz(a)))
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


def _build_coffee_machine(dims: dict) -> list[Part]:
    """Base plate (drip tray), back column at -x, top overhang towards +x, nozzle under it above (0, 0).

    dims: base [x, y, z] full sizes, column (thickness along x), height (overall), overhang (length of
    the top beyond the column's front face), nozzle (height of the nozzle tip above the table),
    optional width (of column and top along y, default 0.85 x base y), top (thickness, default 0.04).
    """
    bx, by, bz = (float(v) for v in dims.get("base", (0.18, 0.16, 0.015)))
    col = float(dims.get("column", 0.05))
    H = float(dims.get("height", 0.30))
    over = float(dims.get("overhang", 0.12))
    tip = float(dims.get("nozzle", 0.24))
    wy = float(dims.get("width", 0.85 * by))
    top = float(dims.get("top", 0.04))
    xb = -bx / 2  # back edge
    xf = xb + col  # column front face
    parts = [
        Part("box", (bx / 2, by / 2, bz / 2), (0.0, 0.0, bz / 2)),  # base / drip tray
        Part("box", (col / 2, wy / 2, (H - bz) / 2), (xb + col / 2, 0.0, bz + (H - bz) / 2)),  # column
    ]
    x_end = max(xf + over, 0.03)
    parts.append(Part("box", ((x_end - xf) / 2, wy / 2, top / 2), ((xf + x_end) / 2, 0.0, H - top / 2)))  # top
    nz_top = H - top
    if tip < nz_top:
        parts.append(Part("cylinder", (0.012, (nz_top - tip) / 2), (0.0, 0.0, (tip + nz_top) / 2)))  # nozzle
    return parts


def _build_box(dims: dict) -> list[Part]:
    """A plain box resting on the table. dims: size [x, y, z] full sizes."""
    sx, sy, sz = (float(v) for v in dims.get("size", (0.05, 0.05, 0.05)))
    return [Part("box", (sx / 2, sy / 2, sz / 2), (0.0, 0.0, sz / 2))]


def _build_book(dims: dict) -> list[Part]:
    """A closed book standing upright: dims size [depth x (the slide direction), thickness y, height z]."""
    sx, sy, sz = (float(v) for v in dims.get("size", (0.12, 0.035, 0.16)))
    return [Part("box", (sx / 2, sy / 2, sz / 2), (0.0, 0.0, sz / 2))]


def _build_shelf(dims: dict) -> list[Part]:
    """A book shelf open at the front (+x) and the top: a back board at -x and vertical dividers, standing
    on the table, with ``slots`` slots side by side along y; the middle slot is centred on the origin.

    dims: depth (along x), height (of the dividers), slot (clear width of a slot), board (thickness),
    slots (count, odd), back (height of the back board, default the dividers')."""
    depth = float(dims.get("depth", 0.16))
    h = float(dims.get("height", 0.11))
    slot = float(dims.get("slot", 0.06))
    t = float(dims.get("board", 0.012))
    n = int(dims.get("slots", 3))
    back_h = float(dims.get("back", h))
    pitch = slot + t
    ys = (np.arange(n + 1) - n / 2) * pitch  # divider centres; slot k lies between ys[k] and ys[k + 1]
    parts = [Part("box", (t / 2, depth / 2, h / 2), (0.0, float(y), h / 2), _rz(np.pi / 2)) for y in ys]
    width = float(ys[-1] - ys[0]) + t
    parts.append(Part("box", (t / 2, width / 2, back_h / 2), (-depth / 2 - t / 2, 0.0, back_h / 2)))
    return parts


def _ry(a: float) -> np.ndarray:
    return Rotation.from_euler("y", a).as_matrix()


def _build_bowl(dims: dict) -> list[Part]:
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
        R = _rz(a) @ _ry(flare)  # box x = radial; tilt its top outwards
        z = h / 2 + w / 2 * np.sin(flare)  # the box's lower inner edge on the table, not below it
        parts.append(Part("box", (w / 2, half_t, slant / 2), (rmid * np.cos(a), rmid * np.sin(a), z), R))
    parts.append(Part("cylinder", (rb - w * 0.9, w / 2), (0.0, 0.0, w / 2)))
    return parts


def _bar(p0, p1, width: float, thick: float) -> Part:
    """A straight bar of square-ish section from p0 to p1 (both in the x-y plane at z = thick / 2)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    L = float(np.hypot(*d))
    c = (p0 + p1) / 2
    return Part("box", ((L + width) / 2, width / 2, thick / 2), (float(c[0]), float(c[1]), thick / 2),
                _rz(float(np.arctan2(d[1], d[0]))))


def _hanger_outline(dims: dict) -> dict:
    """The hanger's outline in its own plane (before centring): bar end points and the hook seat."""
    span = float(dims.get("span", 0.22))
    body = float(dims.get("body", 0.08))  # bottom bar to the shoulders' apex
    neck = float(dims.get("neck", 0.035))
    gap = float(dims.get("hook_gap", 0.04))  # clear width inside the hook
    drop = float(dims.get("hook_drop", 0.035))  # how far the hook's tip hangs below its top bar
    w = float(dims.get("bar", 0.012))
    c = gap / 2 + w / 2  # the hook's two legs at x = +c (neck) and x = -c (tip): seat centred at x = 0
    top = body + neck
    bars = [((-span / 2, 0.0), (span / 2, 0.0)),  # bottom bar
            ((-span / 2, 0.0), (0.0, body)), ((span / 2, 0.0), (0.0, body)),  # shoulders
            ((0.0, body), (c, body)), ((c, body), (c, top)),  # neck
            ((c, top), (-c, top)), ((-c, top), (-c, top - drop))]  # hook
    return {"bars": bars, "seat": (0.0, top - w / 2), "width": w}


def _hanger_centre(dims: dict) -> np.ndarray:
    """Offset that puts the hanger's footprint centre on the origin."""
    o = _hanger_outline(dims)
    pts = np.array([p for bar in o["bars"] for p in bar])
    return (pts.min(axis=0) + pts.max(axis=0)) / 2


def _build_hanger(dims: dict) -> list[Part]:
    """A clothes hanger lying flat: bottom bar along x, shoulders, neck and an open hook along +y (its
    opening towards -y), all bars ``bar`` wide in the plane; the bottom bar (a trouser bar) ``thick``
    thick, the rest ``thin`` (so a hand lying on the table can only take it by its trouser bar).

    dims: span, body, neck, hook_gap, hook_drop, bar, thick, thin."""
    o = _hanger_outline(dims)
    thick = float(dims.get("thick", 0.02))
    thin = float(dims.get("thin", thick))
    off = _hanger_centre(dims)
    return [_bar(np.asarray(a) - off, np.asarray(b) - off, o["width"], thick if i == 0 else thin)
            for i, (a, b) in enumerate(o["bars"])]


def hook_seat(obj: dict, clearance: float = 0.0) -> np.ndarray:
    """Where a bar of half thickness ``clearance`` lies inside the hook, touching its top bar (object
    frame; for writing a hang task's goal)."""
    dims = dict(obj.get("dims") or {})
    o = _hanger_outline(dims)
    x, y = np.asarray(o["seat"]) - _hanger_centre(dims)
    return np.array([x, y - clearance, float(dims.get("thin", dims.get("thick", 0.02))) / 2])


def _build_rack(dims: dict) -> list[Part]:
    """A rack with one post at the back (-x) and a rail cantilevered along +x at ``height``, open at its
    front end, so a hook threads onto it; a base plate under the post.

    dims: height (rail centre), rail (length beyond the post), bar (rail thickness), post (width),
    base [x, y, z] full sizes."""
    H = float(dims.get("height", 0.30))
    L = float(dims.get("rail", 0.20))
    b = float(dims.get("bar", 0.012))
    pw = float(dims.get("post", 0.025))
    bx, by, bz = (float(v) for v in dims.get("base", (0.12, 0.16, 0.012)))
    x_post = -L / 2  # the rail runs from the post to x = +L / 2
    return [
        Part("box", (bx / 2, by / 2, bz / 2), (x_post, 0.0, bz / 2)),
        Part("box", (pw / 2, pw / 2, (H + b / 2 - bz) / 2), (x_post - pw / 2, 0.0, bz + (H + b / 2 - bz) / 2)),
        Part("box", (L / 2, b / 2, b / 2), (0.0, 0.0, H)),
    ]


BUILDERS: dict[str, Callable[[dict], list[Part]]] = {
    "mug": _build_mug,
    "teacup": _build_mug,
    "pitcher": _build_mug,  # a tall mug (a handle on +x when it has one); it pours over its -x lip
    "coffee_machine": _build_coffee_machine,
    "box": _build_box,
    "book": _build_book,
    "shelf": _build_shelf,
    "bowl": _build_bowl,
    "hanger": _build_hanger,
    "rack": _build_rack,
}


def _mug_anchors(dims: dict, n: int) -> np.ndarray:
    r = float(dims.get("radius", 0.032)) - float(dims.get("wall", 0.006)) / 2
    h = float(dims.get("height", 0.09))
    a = np.pi / 2 + 2 * np.pi * (np.arange(n) + 0.5) / n
    return np.stack([r * np.cos(a), r * np.sin(a), np.full(n, h)], axis=1)


ANCHORS: dict[str, Callable[[dict, int], np.ndarray]] = {"mug": _mug_anchors, "teacup": _mug_anchors,
                                                         "pitcher": _mug_anchors}


def inside(obj: dict, points: np.ndarray) -> np.ndarray:
    """Which points (N x 3, in the object frame) lie inside an open vessel's cavity (below the rim,
    within the walls); the pour task counts its water particles with this."""
    v = vessel_dims(obj)
    p = np.atleast_2d(np.asarray(points, float))
    r_in = v["bottom"] + (v["radius"] - v["bottom"]) * np.clip(p[:, 2] / v["height"], 0.0, 1.0) - v["wall"]
    return (np.hypot(p[:, 0], p[:, 1]) < r_in) & (p[:, 2] > 0.0) & (p[:, 2] < v["height"])


# ----------------------------------------------------------------------------------------- public
def parts(obj: dict) -> list[Part]:
    """Convex parts of a task object (``{"type", "dims", ...}``), in the object frame."""
    kind = obj["type"]
    if kind not in BUILDERS:
        raise ValueError(f"unknown object type '{kind}'{did_you_mean(kind, BUILDERS)} (known: {', '.join(BUILDERS)})")
    return BUILDERS[kind](dict(obj.get("dims") or {}))


def mesh(obj: dict) -> trimesh.Trimesh:
    """Visual mesh of a task object: the union (concatenation) of its parts' meshes, object frame."""
    return trimesh.util.concatenate([p.trimesh() for p in parts(obj)])


def height(obj: dict) -> float:
    """Top of the object above its origin (the table), metres."""
    return float(mesh(obj).bounds[1, 2])


def anchors(obj: dict, n: int = 4) -> np.ndarray:
    """``n`` string attachment points (n x 3, object frame) on the object's top."""
    kind = obj["type"]
    if kind in ANCHORS:
        return ANCHORS[kind](dict(obj.get("dims") or {}), n)
    lo, hi = mesh(obj).bounds
    c = (lo + hi) / 2
    rad = 0.35 * float(np.min(hi[:2] - lo[:2]))
    a = np.pi / 4 + 2 * np.pi * np.arange(n) / n
    return np.stack([c[0] + rad * np.cos(a), c[1] + rad * np.sin(a), np.full(n, hi[2])], axis=1)


def footprint_radius(obj: dict) -> float:
    """Radius of the smallest origin-centred disc holding the object's footprint."""
    v = mesh(obj).vertices
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))
