"""Builders of the object library's closed and open-frame shapes (everything but the open vessels of
plugins/sim/vessels.py): coffee machine, box, book, shelf, hanger (and its hook seat), rack.

Each builder takes the task object's ``dims`` and returns its convex parts in the object frame (origin at
the centre of the footprint on the table, z up).
"""
from __future__ import annotations

import numpy as np

from plugins.sim.primitives import Part, bar, rot_z


def build_coffee_machine(dims: dict) -> list[Part]:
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


def build_box(dims: dict) -> list[Part]:
    """A plain box resting on the table. dims: size [x, y, z] full sizes."""
    sx, sy, sz = (float(v) for v in dims.get("size", (0.05, 0.05, 0.05)))
    return [Part("box", (sx / 2, sy / 2, sz / 2), (0.0, 0.0, sz / 2))]


def build_book(dims: dict) -> list[Part]:
    """A closed book standing upright: dims size [depth x (the slide direction), thickness y, height z]."""
    sx, sy, sz = (float(v) for v in dims.get("size", (0.12, 0.035, 0.16)))
    return [Part("box", (sx / 2, sy / 2, sz / 2), (0.0, 0.0, sz / 2))]


def build_shelf(dims: dict) -> list[Part]:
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
    parts = [Part("box", (t / 2, depth / 2, h / 2), (0.0, float(y), h / 2), rot_z(np.pi / 2)) for y in ys]
    width = float(ys[-1] - ys[0]) + t
    parts.append(Part("box", (t / 2, width / 2, back_h / 2), (-depth / 2 - t / 2, 0.0, back_h / 2)))
    return parts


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
    pts = np.array([p for b in o["bars"] for p in b])
    return (pts.min(axis=0) + pts.max(axis=0)) / 2


def build_hanger(dims: dict) -> list[Part]:
    """A clothes hanger lying flat: bottom bar along x, shoulders, neck and an open hook along +y (its
    opening towards -y), all bars ``bar`` wide in the plane; the bottom bar (a trouser bar) ``thick``
    thick, the rest ``thin`` (so a hand lying on the table can only take it by its trouser bar).

    dims: span, body, neck, hook_gap, hook_drop, bar, thick, thin."""
    o = _hanger_outline(dims)
    thick = float(dims.get("thick", 0.02))
    thin = float(dims.get("thin", thick))
    off = _hanger_centre(dims)
    return [bar(np.asarray(a) - off, np.asarray(b) - off, o["width"], thick if i == 0 else thin)
            for i, (a, b) in enumerate(o["bars"])]


def hook_seat(obj: dict, clearance: float = 0.0) -> np.ndarray:
    """Where a bar of half thickness ``clearance`` lies inside the hook, touching its top bar (object
    frame; for writing a hang task's goal)."""
    dims = dict(obj.get("dims") or {})
    o = _hanger_outline(dims)
    x, y = np.asarray(o["seat"]) - _hanger_centre(dims)
    return np.array([x, y - clearance, float(dims.get("thin", dims.get("thick", 0.02))) / 2])


def build_rack(dims: dict) -> list[Part]:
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
