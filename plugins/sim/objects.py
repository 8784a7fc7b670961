"""Procedural object library of the embedded world: the object types and the queries on a task object.

An object is a list of CONVEX ``Part`` s (plugins/sim/primitives.py) in the object frame, so MuJoCo
collides with each part exactly (a hollow mug is a ring of wall boxes, not one convex hull). The same
parts give the visual mesh (one trimesh per object, the union of the part meshes), used for rendering
checks, the hidden truth and ``mesh=sim``.

Adding a type: write ``def build_<type>(dims) -> list[Part]`` (open vessels in plugins/sim/vessels.py,
other shapes in plugins/sim/shapes.py) and register it in ``BUILDERS`` (optionally an anchor function in
``ANCHORS`` for the puppet strings).

Frames: every object's origin sits at the centre of its footprint on the table, z up.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import trimesh

from plugins.sim import shapes, vessels
from plugins.sim.primitives import Part
from registry.options import did_you_mean

BUILDERS: dict[str, Callable[[dict], list[Part]]] = {
    "mug": vessels.build_mug,
    "teacup": vessels.build_mug,
    "pitcher": vessels.build_mug,  # a tall mug (a handle on +x when it has one); it pours over its -x lip
    "coffee_machine": shapes.build_coffee_machine,
    "box": shapes.build_box,
    "book": shapes.build_book,
    "shelf": shapes.build_shelf,
    "bowl": vessels.build_bowl,
    "hanger": shapes.build_hanger,
    "rack": shapes.build_rack,
}

ANCHORS: dict[str, Callable[[dict, int], np.ndarray]] = {"mug": vessels.mug_anchors, "teacup": vessels.mug_anchors,
                                                         "pitcher": vessels.mug_anchors}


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
