"""The solid of ``mesh=stereo`` and ``mesh=rgbd``: the seen surface carved into a voxel grid, the unseen back
completed by the stated assumptions (the mirror about the visible rim or a round body's axis, found in
``round_body.py``; else the seen footprint, solid under a seen top), and its closed surface by marching
cubes. ``stereo.py`` documents the assumptions."""
from __future__ import annotations

import cv2
import numpy as np

from plugins.common.o3d import open3d
from plugins.mesh.round_body import body_circles, round_axis_x
from registry import se3
from registry.options import InputError


class MeshError(InputError):
    """The stereo pair or the mask cannot give a mesh; the message names the object and the cause."""

def carve(local: np.ndarray, depth: np.ndarray, mask: np.ndarray, K: np.ndarray, T_cam_mesh: np.ndarray,
          rim_quantile: float, voxel: float, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Occupancy grid (bool, x y z) of the mirrored solid in the mesh frame, and its first voxel's centre."""
    local = local[local[:, 2] > -0.01]  # nothing below the support plane
    round_x = round_axis_x(local)
    body = body_circles(local) if round_x is None else None
    if body is not None and not body.holds(local):
        body = None  # circles in some slices (a column's, a book's edges), not a round body beside a handle
    x0 = round_x if round_x is not None else body.x if body is not None else mirror_plane(local, rim_quantile)
    lo = np.array([local[:, 0].min(), local[:, 1].min(), 0.0]) - 2 * voxel
    lo[2] = 0.5 * voxel  # the lowest voxel centres half a voxel up: the surface's bottom on the plane
    # far enough back for the mirror image, and for every seen point (the mirror may be refused)
    back = max(2 * x0 - local[:, 0].min(), local[:, 0].max())
    hi = np.array([back, local[:, 1].max(), local[:, 2].max()]) + 2 * voxel
    axes = [np.arange(a, b + voxel, voxel) for a, b in zip(lo, hi)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    shape = [len(a) for a in axes]
    seen = visible_solid(grid, depth, mask, K, T_cam_mesh, tol).reshape(shape)
    mirrored = grid.copy()
    mirrored[:, 0] = 2 * x0 - mirrored[:, 0]
    both = seen & visible_solid(mirrored, depth, mask, K, T_cam_mesh, tol).reshape(shape)
    if body is not None:  # the body mirrored through its axis, the handle only as the view allows it:
        # mirrored whole, a handle seen turned towards the camera would grow a twin behind
        in_body = body.contains(grid, voxel).reshape(shape)
        thin = visible_solid(grid, depth, mask, K, T_cam_mesh, tol, max_behind=REFUSED_THICKNESS).reshape(shape)
        cells = footprint(seen_points(depth, mask, K, T_cam_mesh), lo, shape, voxel)
        both = (both & in_body) | (thin & cells[:, :, None] & ~in_body)
    if explains(both, local, lo, voxel) >= MIRROR_KEEPS:
        if round_x is not None or body is not None:  # a cup or a jug: its inside, hidden behind the near rim, is empty
            both &= ~hidden_inside(seen_points(depth, mask, K, T_cam_mesh), x0, lo, shape, voxel)[:, :, None]
        return both, lo
    # the mirror must not cut away what was seen (a flat or lopsided object is not symmetric about it):
    # then the solid is what the view allows, bounded behind by the support plane and a thickness
    thin = visible_solid(grid, depth, mask, K, T_cam_mesh, tol, max_behind=REFUSED_THICKNESS).reshape(shape)
    if local[:, 2].max() > FOOTPRINT_MAX_HEIGHT:
        return thin, lo
    # and a low object stands on the footprint its seen surface covers from above: the camera sees all of
    # its top, so the slanted view's shadow behind it is empty (else a flat bar grows a wedge on its far
    # side, where no grasp finds a face parallel to its near one). A tall one's walls hide their depth
    # (a rack's post seen from the front): there the thickness alone bounds it
    pts = seen_points(depth, mask, K, T_cam_mesh)
    cells = footprint(pts, lo, shape, voxel)
    if opening(cells) >= OPENING_CELLS:  # a container: its rim rings an inside the view does not show
        return thin & cells[:, :, None], lo
    # a closed one is solid under each seen part of its top down to the table, however far behind the
    # seen surface (a book standing edge-on is deeper along the slanted ray than the thickness); over
    # cells nothing was seen from, the thickness bounds it
    top = column_tops(pts, lo, shape, voxel)
    z = grid[:, 2].reshape(shape)
    under_top = seen & (z <= top[:, :, None] + voxel)
    solid = np.where(np.isfinite(top)[:, :, None], under_top, thin)
    return solid & cells[:, :, None], lo


MIRROR_KEEPS = 0.9  # share of the observed points the mirrored solid must still contain
REFUSED_THICKNESS = 0.04  # metres behind the seen surface, along the ray, when the mirror is refused
# (for a low closed object, only where no top was seen)
OPENING_CELLS = 4  # a refused mirror's low object whose footprint encloses this many cells is open
FOOTPRINT_MAX_HEIGHT = 0.2  # metres: a refused mirror's object up to this tall stands on its seen footprint


def seen_points(depth: np.ndarray, mask: np.ndarray, K: np.ndarray, T_cam_mesh: np.ndarray) -> np.ndarray:
    """Every masked pixel's surface point (mesh frame), the mask's edge pixels left out (their depth
    mixes the object's with what lies behind it)."""
    inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    v, u = np.nonzero(inner & (depth > 0))
    z = depth[v, u]
    pts = np.column_stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
    return se3.apply(se3.inv(T_cam_mesh), pts)


def opening(cells: np.ndarray) -> int:
    """Cells the footprint encloses without covering: a container's inside, hidden behind its near rim."""
    return int(opening_cells(cells).sum())


def hidden_inside(pts: np.ndarray, x0: float, lo: np.ndarray, shape, voxel: float) -> np.ndarray:
    """The (x, y) cells a round body's footprint (its seen points', with their mirror image about x = x0)
    encloses without covering: a container's inside; none for a closed body (``OPENING_CELLS``)."""
    cells = footprint(pts, lo, shape, voxel)
    i = np.arange(shape[0])
    j = np.round((2 * x0 - (lo[0] + i * voxel) - lo[0]) / voxel).astype(int)  # the mirror's cell of each row
    ok = (j >= 0) & (j < shape[0])
    mirrored = np.zeros_like(cells)
    mirrored[i[ok]] = cells[j[ok]]
    both = cells | mirrored
    inside = opening_cells(both)
    return inside if inside.sum() >= OPENING_CELLS else np.zeros_like(both)


def opening_cells(cells: np.ndarray) -> np.ndarray:
    """The cells ``cells`` enclose without covering."""
    import scipy.ndimage as ndi

    return ndi.binary_fill_holes(cells) & ~cells


def column_tops(local: np.ndarray, lo: np.ndarray, shape, voxel: float) -> np.ndarray:
    """The highest seen point over each (x, y) cell of the grid (-inf where none is)."""
    idx = np.floor((local[:, :2] - lo[:2]) / voxel + 0.5).astype(int)
    ok = np.all((idx >= 0) & (idx < np.array(shape[:2])), axis=1)
    top = np.full(shape[:2], -np.inf)
    np.maximum.at(top, (idx[ok, 0], idx[ok, 1]), local[ok, 2])
    return top


def footprint(local: np.ndarray, lo: np.ndarray, shape, voxel: float) -> np.ndarray:
    """The (x, y) cells of the grid under a seen point, small gaps closed."""
    import scipy.ndimage as ndi

    idx = np.floor((local[:, :2] - lo[:2]) / voxel + 0.5).astype(int)
    ok = np.all((idx >= 0) & (idx < np.array(shape[:2])), axis=1)
    cells = np.zeros(shape[:2], dtype=bool)
    cells[idx[ok, 0], idx[ok, 1]] = True
    cells = ndi.binary_closing(cells, iterations=2, border_value=0)
    return ndi.binary_dilation(cells, iterations=1)


def explains(occ: np.ndarray, points: np.ndarray, lo: np.ndarray, voxel: float) -> float:
    """Share of ``points`` within one voxel of the occupied ones."""
    import scipy.ndimage as ndi

    grown = ndi.binary_dilation(occ, iterations=1)
    idx = np.round((points - lo) / voxel).astype(int)
    ok = np.all((idx >= 0) & (idx < np.array(occ.shape)), axis=1)
    hits = np.zeros(len(points), dtype=bool)
    hits[ok] = grown[idx[ok, 0], idx[ok, 1], idx[ok, 2]]
    return float(hits.mean()) if len(points) else 0.0


def mirror_plane(local: np.ndarray, side: float) -> float:
    """x of the mirror plane of a body that is not round (``round_axis_x``): where the object is widest
    across the view, its silhouette's left and right edges lie (the points in the outer ``1 - side`` of its
    width); for a body symmetric about that plane they sit on it. (The far rim of an open top is seen too,
    so the farthest points would put it too far.)"""
    y = local[:, 1]
    mid, half = 0.5 * (y.min() + y.max()), 0.5 * (y.max() - y.min())
    edge = np.abs(y - mid) >= side * half
    return float(np.median(local[edge, 0])) if edge.sum() >= 3 else float(np.median(local[:, 0]))


def visible_solid(points: np.ndarray, depth: np.ndarray, mask: np.ndarray, K: np.ndarray, T_cam_mesh: np.ndarray,
                  tol: float, max_behind: float = np.inf) -> np.ndarray:
    """Points (mesh frame) that project into the mask and are not in front of the surface seen there
    (nor more than ``max_behind`` behind it)."""
    p = se3.apply(T_cam_mesh, points)
    z = p[:, 2]
    ok = z > 1e-3
    u = np.full(len(p), -1)
    v = np.full(len(p), -1)
    u[ok] = np.round(K[0, 0] * p[ok, 0] / z[ok] + K[0, 2]).astype(int)
    v[ok] = np.round(K[1, 1] * p[ok, 1] / z[ok] + K[1, 2]).astype(int)
    H, W = mask.shape
    ok &= (u >= 0) & (u < W) & (v >= 0) & (v < H)
    inside = np.zeros(len(p), dtype=bool)
    inside[ok] = mask[v[ok], u[ok]]
    seen = np.zeros(len(p))
    seen[ok] = depth[v[ok], u[ok]]
    in_front = inside & (seen > 0) & (z < seen - tol)
    too_far = inside & (seen > 0) & (z > seen + max_behind)
    return inside & ~in_front & ~too_far


def surface(occ: np.ndarray, origin: np.ndarray, voxel: float, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """The closed surface of an occupancy grid: marching cubes, the largest piece, smoothed, decimated."""
    o3d = open3d()
    import trimesh
    from skimage.measure import marching_cubes

    if occ.sum() < 8:
        raise MeshError("mesh=stereo: the carved solid is empty (mask and stereo depth disagree)")
    padded = np.pad(occ, 1).astype(np.float32)
    verts, faces, _, _ = marching_cubes(padded, level=0.5)
    verts = (verts - 1) * voxel + origin
    tm = trimesh.Trimesh(verts, faces[:, ::-1], process=True)  # outward normals
    pieces = tm.split(only_watertight=False)
    tm = max(pieces, key=lambda m: m.volume if m.is_watertight else 0.0) if len(pieces) else tm
    trimesh.smoothing.filter_taubin(tm, iterations=10)
    if len(tm.faces) > max_faces:
        m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(tm.vertices), o3d.utility.Vector3iVector(tm.faces))
        m = m.simplify_quadric_decimation(max_faces)
        small = trimesh.Trimesh(np.asarray(m.vertices), np.asarray(m.triangles), process=True)
        if small.is_watertight:
            tm = small
    if tm.volume < 0:
        tm.invert()
    return np.asarray(tm.vertices, dtype=np.float64), np.asarray(tm.faces, dtype=np.int64)
