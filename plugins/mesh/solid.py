"""The solid of ``mesh=stereo`` and ``mesh=rgbd``: the seen surface carved into a voxel grid, the unseen back
completed by the stated assumptions (the mirror about the visible rim; else the seen footprint, solid under a
seen top), and its closed surface by marching cubes. ``stereo.py`` documents the assumptions."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plugins.common.o3d import open3d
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


ROUND_BAND = 0.01  # metres: the height of the slices a round body's circles are fitted to
ROUND_TOL = 0.003  # metres: a point this near a slice's circle is on it (a mug's handle is not)
ROUND_RMS = 0.0015  # metres: the largest RMS of the points on it, for the slice to count as round ...
ROUND_ON = 0.7  # ... the least share of the slice's points on it ...
ROUND_ARC_DEG = 100.0  # ... and the least angle of the circle they span
ROUND_SLICES = 0.9  # the share of slices that must be round: a body of revolution (a mug's handle is not)


def circle_fit(xy: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """The least-squares circle through 2-D points (Kasa's algebraic fit), refitted on the points within
    ``ROUND_TOL`` of it so that a mug's handle does not pull it: centre, radius, and which points are on it."""
    on = np.ones(len(xy), dtype=bool)
    for _ in range(3):
        A = np.column_stack([xy[on], np.ones(on.sum())])
        sol = np.linalg.lstsq(A, (xy[on] ** 2).sum(axis=1), rcond=None)[0]
        c = 0.5 * sol[:2]
        r = float(np.sqrt(max(sol[2] + c @ c, 0.0)))
        on = np.abs(np.linalg.norm(xy - c, axis=1) - r) <= ROUND_TOL
        if on.sum() < 3:
            break
    return c, r, on


def arc_deg(xy: np.ndarray, c: np.ndarray) -> float:
    """The angle (deg) of the circle about ``c`` that the points span: 360 less the widest empty gap."""
    ang = np.sort(np.degrees(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0])))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 360.0]))
    return float(360.0 - gaps.max())


def round_axis_x(local: np.ndarray) -> float | None:
    """x of a round body's vertical axis, or None when it is not round: the seen side of a cylinder, cup or
    bowl is an arc in each horizontal slice, and the mirror plane of its back belongs at the arc's centre.
    The silhouette's edge points lie in front of that centre (the mask's eroded edge and a circle's slant
    there put them 1-2 cm forward on a 3 cm radius), so the mirror through them squashed round bodies, and
    a squashed one is not recognised as symmetric about its axis. A slice counts when most of its points
    lie on a circle (``ROUND_ON``, ``ROUND_RMS``) whose diameter is about their width and whose arc they
    span for ``ROUND_ARC_DEG`` or more; nearly every slice must (``ROUND_SLICES``): a mug's body is round
    but its handle is not, and its mesh registered 9 deg off with the mirror through the body's axis."""
    z = local[:, 2]
    bands = np.arange(z.min() + ROUND_BAND, z.max() - ROUND_BAND, ROUND_BAND)  # the rims apart
    xs = []
    for lo in bands:
        xy = local[(z >= lo) & (z < lo + ROUND_BAND), :2]
        if len(xy) < 30:
            continue
        c, r, on = circle_fit(xy)
        if on.sum() < max(ROUND_ON * len(xy), 3):
            continue
        rms = float(np.sqrt(np.mean((np.linalg.norm(xy[on] - c, axis=1) - r) ** 2)))
        width = float(np.ptp(xy[on, 1]))
        if rms <= ROUND_RMS and arc_deg(xy[on], c) >= ROUND_ARC_DEG and 0.8 <= 2 * r / max(width, 1e-9) <= 1.35:
            xs.append(c[0])
    return float(np.median(xs)) if len(xs) >= max(ROUND_SLICES * len(bands), 2) else None


BODY_ON = 0.6  # a slice whose circle holds this share of its points (a mug's handle takes the rest) ...
BODY_RMS = 0.002  # ... within this RMS (metres; stereo points are noisier than the RGB-D ones) ...
BODY_ARC_DEG = 75.0  # ... over at least this arc ...
BODY_SLICES = 0.5  # ... in at least this share of the slices: a round body, with a handle or without
BODY_HOLDS = 0.7  # the share of the seen points within its circles, for the body to be mirrored about its axis
BODY_STEP = 0.25  # and the most its radius changes from one slice to the next, as a share of its median
HANDLE_OUT = 0.01  # a handle: points this far (m) beyond the body's circles ...
HANDLE_SHARE = 0.02  # ... at least this share of the seen points (mugs: 7-8% beyond 6 mm; stack's bowl: none past 7 mm)


@dataclass(frozen=True)
class BodyCircles:
    """A round body's vertical axis (mesh frame) and its radius at each slice's height."""

    x: float
    y: float
    heights: np.ndarray  # the slices' mid-heights (m), rising
    radii: np.ndarray

    def holds(self, local: np.ndarray) -> bool:
        """Whether the object is this body and a handle: most of its points within the circles, whose
        radius changes little from slice to slice (a book's edges fit circles, of radii jumping 1.3 -> 2.9 cm),
        and a few well beyond them. Without a handle (stack's flared blue bowl, refused by ``round_axis_x``)
        the rim mirror stays: mirrored about its axis the bowl's Chamfer fell 6.0 -> 4.3 mm, but its track
        as a still target wandered 2.5-3.3 cm and stack's filter kept none of its demos."""
        smooth = np.abs(np.diff(self.radii)).max() <= BODY_STEP * np.median(self.radii)
        handle = self.beyond(local) > HANDLE_OUT
        return bool(smooth and self.contains(local, 2 * ROUND_TOL).mean() >= BODY_HOLDS
                    and handle.mean() >= HANDLE_SHARE)

    def beyond(self, points: np.ndarray) -> np.ndarray:
        """How far (m) each point lies outside the body's circle at its height (negative inside)."""
        r = np.interp(points[:, 2], self.heights, self.radii)
        return np.hypot(points[:, 0] - self.x, points[:, 1] - self.y) - r

    def contains(self, points: np.ndarray, voxel: float) -> np.ndarray:
        """Which points lie within the body (its radius at their height, interpolated; a voxel's slack)."""
        return self.beyond(points) <= 0.5 * voxel


def body_circles(local: np.ndarray) -> BodyCircles | None:
    """A round body, a mug's with its handle too, in the mesh frame: the median centre of the horizontal
    slices' circles (each fitted on the points near it, so a handle does not pull it) and each slice's
    radius; None when the object is not round. Its y (across the view) is the mesh's origin
    (``body_axis_y``); its x, the plane a mug's body is mirrored about: a handle in profile spoils too
    many slices for ``round_axis_x``, and the mirror through the silhouette's edges (one of them the
    handle's) cut the seen inner back wall away, so the mug's far side was a 4 cm shell behind the near
    one, open at the bottom (place's mug 1.6 cm short of its back below the handle), and it fitted the
    camera's mask better upside down."""
    local = local[local[:, 2] > -0.01]
    z = local[:, 2]
    bands = np.arange(z.min() + ROUND_BAND, z.max() - ROUND_BAND, ROUND_BAND)
    found = []  # (mid-height, centre, radius) of each slice that is one circle but for a handle
    for lo in bands:
        xy = local[(z >= lo) & (z < lo + ROUND_BAND), :2]
        if len(xy) < 30:
            continue
        c, r, on = circle_fit(xy)
        if on.sum() < max(BODY_ON * len(xy), 3):
            continue
        rms = float(np.sqrt(np.mean((np.linalg.norm(xy[on] - c, axis=1) - r) ** 2)))
        if rms <= BODY_RMS and arc_deg(xy[on], c) >= BODY_ARC_DEG:
            found.append((lo + 0.5 * ROUND_BAND, c, r))
    if len(found) < max(BODY_SLICES * len(bands), 2):
        return None
    h = np.array([f[0] for f in found])
    c = np.median(np.array([f[1] for f in found]), axis=0)
    # the lowest and highest slices stand for the body down to the table and up to its rim
    h = np.concatenate([[0.0], h, [z.max()]])
    r = np.array([f[2] for f in found])
    return BodyCircles(float(c[0]), float(c[1]), h, np.concatenate([r[:1], r, r[-1:]]))


def body_axis_y(local: np.ndarray) -> float | None:
    """y (across the view) of a round body's vertical axis, a mug's with its handle too, in the mesh frame;
    None when the object is not round. The footprint's centre is pulled sideways by a handle seen in
    profile (by half its length: 1.7 cm on the mugs, so a mug tracked turned half round was believed 3.4 cm
    from where it was). Along the view the footprint's centre is as near the axis as the circles' (both
    within 0.4 cm on the mugs; the mirror plane was 1.9 cm in front of it)."""
    body = body_circles(local)
    return None if body is None else body.y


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
