"""The model side of tracker=icp: one object's mesh as ICP points with normals, its silhouette at a
pose, and the helpers registration needs (back-projection, a deterministic voxel filter, the
orientation grid)."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from plugins.common.o3d import open3d
from registry import se3
from registry.artifacts import Mesh


def backproject(depth: np.ndarray, mask: np.ndarray, K: np.ndarray) -> np.ndarray:
    """N x 3 camera-frame points of the pixels in ``mask`` with valid depth."""
    v, u = np.nonzero(mask & (depth > 0))
    z = depth[v, u].astype(np.float64)
    return np.column_stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])


def voxel_filter(pts: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the first, in pixel order) per occupied voxel: deterministic, unlike a hash-map filter
    run in parallel."""
    _, first = np.unique(np.floor(pts / voxel).astype(np.int64), axis=0, return_index=True)
    return pts[np.sort(first)]


def orientation_hypotheses(spins: int = 3) -> np.ndarray:
    """Rotations covering SO(3) coarsely: the cube's 24, each turned about its own z in ``spins`` steps."""
    cube = Rotation.create_group("O").as_matrix()
    turns = Rotation.from_euler("z", (np.arange(spins) * (90.0 / spins))[:, None], degrees=True).as_matrix()
    return np.einsum("aij,bjk->abik", cube, turns).reshape(-1, 3, 3)


def resting_orientations(R_ref: np.ndarray) -> np.ndarray:
    """The reference orientation turned about its up every 15 deg (the poses of an object at rest)."""
    turns = Rotation.from_euler("z", np.arange(0.0, 360.0, 15.0)[:, None], degrees=True).as_matrix()
    return R_ref @ turns


@dataclass
class Fit:
    T_cam_obj: np.ndarray
    fitness: float  # share of observed points within ``inlier`` of the model
    coverage: float  # share of mask pixels inside the model's silhouette
    iou: float  # silhouette vs mask
    free_space: float  # share of visible model points in front of the observed surface (a violation)

    @property
    def confidence(self) -> float:
        return self.fitness * self.coverage

    @property
    def agreement(self) -> float:
        """What tracking picks its fit by: the confidence, less the model seen in front of the observed
        surface (robust to occlusion: a gripper in front hides points, it puts none of the model in
        front of what is seen). A model slid towards the camera onto its own back wall scores well on
        the confidence alone. Not the confidence itself: a reconstructed mesh's rim seen against the
        background costs a few percent on every frame."""
        return self.confidence * (1.0 - self.free_space)

    @property
    def score(self) -> float:
        return self.fitness * self.iou * (1.0 - self.free_space)


class Model:
    """One object's mesh, ready for ICP (points with normals), silhouettes and ADD."""

    def __init__(self, mesh: Mesh, n_points: int, max_faces: int = 600, seed: int = 0):
        o3d = open3d()
        import trimesh

        tm = mesh.to_trimesh()
        pts, faces = trimesh.sample.sample_surface(tm, n_points, seed=seed)
        self.points = np.asarray(pts, dtype=np.float64)
        self.normals = np.asarray(tm.face_normals[faces], dtype=np.float64)
        self.cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(self.points))
        self.cloud.normals = o3d.utility.Vector3dVector(self.normals)
        self.vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self.outline = coarse(tm, max_faces)  # (vertices, faces) for silhouettes
        self.centre = 0.5 * (self.vertices.min(0) + self.vertices.max(0))
        self.radius = float(np.linalg.norm(self.vertices - self.centre, axis=1).max())
        self.reference = mesh.T_cam_mesh  # where the capture saw it (None: unknown)
        self.handle = find_handle(self.points)  # a round body's one appendage (a mug's handle), or None
        self.parts = None if self.handle is None else split_outline(self.outline, self.handle)

    def silhouette(self, T_cam_obj: np.ndarray, K: np.ndarray, shape: tuple[int, int], outline=None) -> np.ndarray:
        """The mesh's projected silhouette (H x W bool) at a pose (``outline``: of these faces only)."""
        img = np.zeros(shape, dtype=bool)
        win, (v0, u0) = self.silhouette_window(T_cam_obj, K, shape, outline)
        img[v0:v0 + win.shape[0], u0:u0 + win.shape[1]] = win
        return img

    def silhouette_window(self, T_cam_obj: np.ndarray, K: np.ndarray, shape: tuple[int, int], outline=None
                          ) -> tuple[np.ndarray, tuple[int, int]]:
        """The silhouette within its bounding box in the image, and the box's top-left pixel (v, u): the
        same pixels as ``silhouette`` without touching the rest of the frame (the tracker scores a few
        thousand poses a video)."""
        verts, faces = self.outline if outline is None else outline
        v = se3.apply(T_cam_obj, verts)
        z = v[:, 2]
        if (z <= 1e-3).any():
            return np.zeros((0, 0), dtype=bool), (0, 0)
        uv = np.column_stack([K[0, 0] * v[:, 0] / z + K[0, 2], K[1, 1] * v[:, 1] / z + K[1, 2]])
        lo = np.clip(np.floor(uv.min(0)).astype(int) - 1, 0, [shape[1], shape[0]])
        hi = np.clip(np.ceil(uv.max(0)).astype(int) + 2, 0, [shape[1], shape[0]])
        if (hi <= lo).any():  # wholly outside the image
            return np.zeros((0, 0), dtype=bool), (0, 0)
        img = np.zeros((hi[1] - lo[1], hi[0] - lo[0]), dtype=np.uint8)
        tri = uv[faces]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        front = (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > 0  # a closed mesh's front faces cover it
        # one triangle at a time: fillPoly over many would cancel where they overlap (even-odd rule);
        # rounded to 2 bits of sub-pixel precision, then moved by whole pixels into the window
        for t in np.round(tri[front] * 4).astype(np.int32) - 4 * lo.astype(np.int32):
            cv2.fillConvexPoly(img, t, 1, lineType=cv2.LINE_8, shift=2)
        return img.astype(bool), (int(lo[1]), int(lo[0]))


@dataclass(frozen=True)
class Handle:
    """A round body's one appendage about its vertical axis (a mug's or a teacup's handle), in the object
    frame: the one thing that tells the body's turn about its axis."""

    axis_xy: np.ndarray  # where the axis crosses the xy-plane
    body_radius: float


def find_handle(points: np.ndarray, bins: int = 36) -> Handle | None:
    """The handle of a body that is round about its z axis but for one appendage spanning at most 100 deg:
    the farthest point from the axis in each ``bins``-th of a turn is the body's radius in all but a few
    contiguous bins, and well beyond it there. None for anything else (a box, a bowl, a hanger)."""
    c = np.zeros(2)
    for _ in range(3):  # the axis: a circle fitted to the outer wall away from the handle, twice refined
        d = points[:, :2] - c
        r, b = np.hypot(d[:, 0], d[:, 1]), _bin(d, bins)
        if np.bincount(b, minlength=bins).min() == 0:
            return None  # not closed round the axis
        rmax = np.array([r[b == k].max() for k in range(bins)])
        body = float(np.median(rmax))
        out = rmax > body + max(0.01, 0.25 * body)
        wall = ~out[b] & (r > body - 0.006)
        c = _circle_centre(points[wall, :2])
    if not (1 <= out.sum() <= bins * 100 // 360) or _runs(out) != 1:
        return None
    if np.mean(np.abs(rmax[~out] - body) <= 0.15 * body) < 0.9:
        return None  # not round away from the appendage
    d = points[:, :2] - c
    r = np.hypot(d[:, 0], d[:, 1])
    on = out[_bin(d, bins)] & (r > body + 0.006)
    if on.sum() < 0.01 * len(points):
        return None  # too little of it to show
    return Handle(c, body)


def split_outline(outline: tuple[np.ndarray, np.ndarray], handle: Handle) -> tuple[tuple, tuple]:
    """The silhouette mesh's faces of the body and of the handle (centroids off the body's ring)."""
    verts, faces = outline
    c = verts[faces].mean(1)[:, :2] - handle.axis_xy
    off = np.hypot(c[:, 0], c[:, 1]) > handle.body_radius + 0.006
    return (verts, faces[~off]), (verts, faces[off])


def _bin(d: np.ndarray, bins: int) -> np.ndarray:
    return (np.floor((np.arctan2(d[:, 1], d[:, 0]) + np.pi) / (2 * np.pi) * bins).astype(int)) % bins


def _runs(flags: np.ndarray) -> int:
    """How many separate runs of True a circular sequence holds."""
    return int(np.sum(flags & ~np.roll(flags, 1)))


def _circle_centre(xy: np.ndarray) -> np.ndarray:
    """The least-squares circle's centre through 2-D points (Kasa's linear fit)."""
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    sol = np.linalg.lstsq(A, (xy ** 2).sum(1), rcond=None)[0]
    return sol[:2]


def coarse(tm, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh with at most ``max_faces`` faces (quadric decimation), for silhouettes."""
    if len(tm.faces) <= max_faces:
        return np.asarray(tm.vertices, dtype=np.float64), np.asarray(tm.faces, dtype=np.int64)
    o3d = open3d()

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(tm.vertices), o3d.utility.Vector3iVector(tm.faces))
    m = m.simplify_quadric_decimation(max_faces)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)


def turned_deg(fit: Fit, R: np.ndarray) -> float:
    """How far the fit's orientation is turned from ``R`` (degrees)."""
    return float(np.degrees(Rotation.from_matrix(R.T @ fit.T_cam_obj[:3, :3]).magnitude()))
