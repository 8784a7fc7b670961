"""An object's turn about its axis of symmetry, found from its mesh, and taken out of its poses.

A bowl or a handleless pitcher looks the same at any turn about its axis, so a tracker's answer for that
turn is arbitrary: it flips by tens of degrees between frames and differs between videos. A policy that
learns such poses learns noise, and a filter that judges turns rejects good demonstrations. Every pose of
such an object is therefore written with the one turn about its axis that brings it nearest a reference
orientation (the identity in the frame the pose is expressed in): a continuous choice, the same for the
same physical pose, computed the same way in the pipeline and in the rollout.

The axis is found from the mesh alone: the principal axis of its surface whose two other moments are
(nearly) equal, refined so that the surface turned about it by several angles lands back on itself.
"""
from __future__ import annotations

import hashlib
import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy import optimize
from scipy.spatial import cKDTree

TEST_ANGLES_DEG = (25.0, 70.0, 115.0, 160.0)  # no discrete symmetry of a box or a prism passes all four


@dataclass(frozen=True)
class Axis:
    """A line of continuous rotational symmetry, in the mesh frame."""

    direction: np.ndarray  # unit 3-vector
    point: np.ndarray  # a point on the axis
    residual: float  # metres: the 95th percentile distance of the turned surface from itself


def rodrigues(axis: np.ndarray, theta: float | np.ndarray) -> np.ndarray:
    """Rotation matrix (or a stack of them) by ``theta`` radians about the unit ``axis``."""
    theta = np.asarray(theta, dtype=float)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    c, s = np.cos(theta)[..., None, None], np.sin(theta)[..., None, None]
    return c * np.eye(3) + s * K + (1 - c) * np.outer(axis, axis)


def self_misfit(points: np.ndarray, tree: cKDTree, direction: np.ndarray, point: np.ndarray,
                q: float | None = 95) -> float:
    """Distance of ``points`` turned about the line from the surface they sample: the worst over the test
    angles of its ``q``-th percentile (None: of its mean, the smoother measure the refinement uses)."""
    direction = direction / np.linalg.norm(direction)
    worst = 0.0
    for deg in TEST_ANGLES_DEG:
        d = tree.query((points - point) @ rodrigues(direction, np.radians(deg)).T + point)[0]
        worst = max(worst, float(d.mean() if q is None else np.percentile(d, q)))
    return worst


def find_axis(vertices: np.ndarray, faces: np.ndarray, tol: float = 0.003, rel_tol: float = 0.04,
              n: int = 600) -> Axis | None:
    """The mesh's axis of continuous rotational symmetry, or None: the turned surface must land within
    ``max(tol, rel_tol * size)`` of itself (a reconstructed mesh is only nearly symmetric; a mug's
    handle, a hanger or a book are far off)."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if len(faces) == 0 or mesh.area <= 0:
        return None
    dense, _ = trimesh.sample.sample_surface(mesh, 12 * n, seed=0)  # the surface the turned points must meet
    tree = cKDTree(dense)
    points = dense[:: 12]
    centre = points.mean(axis=0)
    size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    limit = max(tol, rel_tol * size)
    best: Axis | None = None
    _, vecs = np.linalg.eigh(np.cov((points - centre).T))
    for k in range(3):  # every principal axis is a candidate; the refined best decides
        d0 = vecs[:, k]
        # the direction as two angles off d0 and the point as two offsets across it: 4 parameters
        u = np.cross(d0, [1.0, 0, 0] if abs(d0[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(d0, u)

        def line(x):
            d = d0 + x[0] * u + x[1] * v
            return d / np.linalg.norm(d), centre + x[2] * u + x[3] * v

        if self_misfit(points, tree, *line(np.zeros(4))) > 3 * limit:
            continue  # not even roughly: skip the refinement
        res = optimize.minimize(lambda x: self_misfit(points, tree, *line(x), q=None), np.zeros(4),
                                method="Powell", options={"xtol": 1e-4, "ftol": 1e-6, "maxfev": 300})
        d, p = line(res.x)
        r = self_misfit(points, tree, d, p)
        if r <= limit and (best is None or r < best.residual):
            best = Axis(direction=d, point=p, residual=r)
    return best


_AXES: dict[bytes, Axis | None] = {}


def axis_of(mesh) -> Axis | None:
    """``find_axis`` of a ``Mesh``, computed once per mesh in a process (the demos, the filter and every
    episode of the rollout ask for it)."""
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    key = hashlib.sha1(v.tobytes() + f.tobytes()).digest()
    if key not in _AXES:
        _AXES[key] = find_axis(v, f)
    return _AXES[key]


def spin_nearest(R_ref: np.ndarray, R: np.ndarray, axis: np.ndarray) -> float:
    """The turn theta about the body ``axis`` for which ``R @ rodrigues(axis, theta)`` is nearest
    ``R_ref`` (largest trace of their difference rotation); closed form."""
    M = R_ref.T @ R
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = np.trace(M) - axis @ M @ axis  # coefficient of cos(theta)
    b = np.trace(M @ K)  # coefficient of sin(theta)
    return float(np.arctan2(b, a))


def canonical(T: np.ndarray, axis: Axis | None, R_ref: np.ndarray | None = None) -> np.ndarray:
    """Pose(s) ``T`` (4x4 or N x 4 x 4, frame -> mesh) with the object turned about its axis so that its
    rotation is nearest ``R_ref`` (default: the identity); unchanged where ``axis`` is None. The turn is
    about the axis line, so the surface stays where it was."""
    if axis is None:
        return T
    T = np.asarray(T, dtype=float)
    single = T.ndim == 2
    Ts = T[None] if single else T
    R_ref = np.eye(3) if R_ref is None else R_ref
    out = Ts.copy()
    for i, Ti in enumerate(Ts):
        S = np.eye(4)
        S[:3, :3] = rodrigues(axis.direction, spin_nearest(R_ref, Ti[:3, :3], axis.direction))
        S[:3, 3] = axis.point - S[:3, :3] @ axis.point  # a turn about the line through axis.point
        out[i] = Ti @ S
    return out[0] if single else out


def canonical_track(track, grasp: str, target: str, axis: Axis | None):
    """A ``PoseTrack`` whose ``grasp`` poses are ``canonical`` in the target's first-frame pose (the frame
    a demonstration is expressed in); the track itself if the object has no axis."""
    if axis is None or grasp not in track.poses or target not in track.poses:
        return track
    T_cam_target0 = track.poses[target][0]
    rel = np.linalg.inv(T_cam_target0)[None] @ track.poses[grasp]
    poses = {**track.poses, grasp: T_cam_target0[None] @ canonical(rel, axis)}
    return dataclasses.replace(track, poses=poses)


def surface_distance(Ta: np.ndarray, Tb: np.ndarray, points: np.ndarray) -> float:
    """How far an object's surface (``points`` in its frame) is at pose ``Tb`` from where it is at ``Ta``
    (m): ADD-S, the mean distance from each point at ``Tb`` to the nearest point at ``Ta``. A turn the
    surface does not show (a bowl's about its axis) counts for nothing, a real move in full."""
    pa = points @ Ta[:3, :3].T + Ta[:3, 3]
    pb = points @ Tb[:3, :3].T + Tb[:3, 3]
    return float(cKDTree(pa).query(pb)[0].mean())
