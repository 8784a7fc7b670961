"""mesh=stereo: a watertight metric mesh of one object from the captured stereo pair.

1. disparity by OpenCV's semi-global matching (``StereoSGBM``) on the rectified pair, depth ``f B / d``;
2. the object's pixels (its mask in the left image, eroded: edge pixels mix object and background),
   back-projected, voxel-filtered and cleared of statistical outliers (open3d);
3. the solid, on a voxel grid: a voxel is inside when it projects into the mask and lies behind the
   surface the disparity sees there (carving), above the support plane, and so does its mirror image. The
   mirror is the stated assumption that completes the unseen back: **the object is mirror-symmetric about
   the vertical plane through its visible rim, across the camera's horizontal viewing direction** (the
   seed completes single views the same way); a round body (circles in its horizontal slices) is
   mirrored through its axis instead, and one beside a handle (a mug's) only within its circles, the
   handle kept as the view allows it (mirrored, a handle turned towards the camera would grow a twin).
   Where the mirror would cut away what was seen (a flat
   or lopsided object), a low object stands on its seen footprint; a closed one (its footprint encloses
   no unseen inside) is solid under each seen part of its top, down to the table (a second stated
   assumption: **no overhang hides empty space under a seen top**), an open one and the rest a thin
   shell behind the seen surface. The support plane is fitted (RANSAC, open3d) to the RGB-D
   depth of the same scene, so "vertical" needs no calibration;
4. its surface by marching cubes (scikit-image), closed by construction, lightly smoothed (Taubin) and
   decimated (open3d's quadric decimation).

The mesh frame: z up (the plane's normal), x along the horizontal viewing direction, origin on the
support plane: on the axis of a round body (a mug's, not pulled aside by its handle), else at the centre
of the footprint. ``T_cam_mesh`` records where the camera saw that frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plugins.common.o3d import open3d
from plugins.mesh.round_body import body_axis_y
from plugins.mesh.solid import MeshError, carve, surface
from registry import se3
from registry.artifacts import Capture, Masks, Mesh
from registry.contracts import MeshPlugin
from registry.options import check


def disparity(left: np.ndarray, right: np.ndarray, num_disparities: int, block_size: int) -> np.ndarray:
    """Left-image disparity in pixels (float32, <= 0 where unmatched)."""
    L, R = (cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in (left, right))
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=num_disparities, blockSize=block_size,
                                 P1=8 * block_size ** 2, P2=32 * block_size ** 2, uniquenessRatio=5,
                                 speckleWindowSize=100, speckleRange=2, mode=cv2.STEREO_SGBM_MODE_HH)
    return sgbm.compute(L, R).astype(np.float32) / 16.0


def support_plane(depth: np.ndarray, K: np.ndarray, exclude: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit normal pointing at the camera, offset) of the dominant plane in a depth image, ``n.p + c = 0``."""
    o3d = open3d()

    v, u = np.nonzero((depth > 0) & ~exclude)
    if len(u) < 500:
        raise MeshError("mesh=stereo: the scene's depth shows too little of the support surface to find 'up'")
    step = max(1, len(u) // 20000)
    z = depth[v[::step], u[::step]].astype(np.float64)
    pts = np.column_stack([(u[::step] - K[0, 2]) * z / K[0, 0], (v[::step] - K[1, 2]) * z / K[1, 1], z])
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    (a, b, c, d), _ = cloud.segment_plane(distance_threshold=0.005, ransac_n=3, num_iterations=300,
                                          probability=0.9999)
    n = np.array([a, b, c])
    scale = np.linalg.norm(n)
    n, d = n / scale, d / scale
    if d < 0:  # the camera (origin) on the positive side: n points towards it, up from the table
        n, d = -n, -d
    return n, float(d)


class StereoMesh(MeshPlugin):
    version = "5"

    @dataclass(frozen=True)
    class Options:
        num_disparities: int = 128  # SGBM's search range (a multiple of 16)
        block_size: int = 5  # SGBM's matching window (odd)
        erode_px: int = 2  # mask edge pixels dropped
        voxel: float = 0.003  # metres (points and the solid's grid)
        outlier_neighbours: int = 20  # statistical outlier removal: neighbours ...
        outlier_std: float = 2.0  # ... and the spread beyond which a point goes
        rim_quantile: float = 0.85  # the mirror plane runs through the points this far out to either side
        max_faces: int = 4000  # the surface is decimated to at most this many triangles
        min_points: int = 200  # fewer: no mesh (the object is hidden or unmatched)
        speckle: float = 0.01  # metres off the local median: a stereo mismatch, filled from its neighbours
        carve_tol: float = 0.003  # metres: how far in front of the stereo surface a voxel may still be solid

        def __post_init__(self):
            check(self.num_disparities > 0 and self.num_disparities % 16 == 0, "num_disparities",
                  f"must be a positive multiple of 16, got {self.num_disparities}")
            check(self.block_size >= 3 and self.block_size % 2 == 1, "block_size",
                  f"must be odd and >= 3, got {self.block_size}")
            check(self.voxel > 0, "voxel", f"must be > 0 (metres), got {self.voxel}")
            check(0.5 <= self.rim_quantile <= 1.0, "rim_quantile", f"must be in [0.5, 1], got {self.rim_quantile}")
            check(self.max_faces >= 100, "max_faces", f"must be >= 100, got {self.max_faces}")
            for k in ("erode_px", "outlier_neighbours", "min_points"):
                check(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")

    def reconstruct(self, capture: Capture, masks: Masks, name: str) -> Mesh:
        o = self.opts
        if masks is None or name not in masks.labels:
            raise MeshError(f"mesh=stereo: no mask of '{name}' in the stereo image")
        K = np.asarray(capture.camera.K, dtype=np.float64)
        mask = masks.of(name, 0)
        pts = self.observed_points(capture, mask, K, name)
        ref_depth = capture.scenes[capture.stereo_scene].depth
        up, c = support_plane(ref_depth, K, exclude=masks.index[0] > 0)
        T_cam_mesh = self.mesh_frame(pts, up, c)
        local = se3.apply(se3.inv(T_cam_mesh), pts)
        depth = self.depth_of(capture, mask, K)
        occ, origin = carve(local, depth, mask, K, T_cam_mesh, o.rim_quantile, o.voxel, o.carve_tol)
        verts, faces = surface(occ, origin, o.voxel, o.max_faces)
        y0 = body_axis_y(local)
        if y0 is not None:  # the origin on a round body's axis: a wrong turn about it moves no centre
            shift = np.array([0.0, y0, 0.0])
            verts, T_cam_mesh = verts - shift, T_cam_mesh @ se3.make(np.eye(3), shift)
        return Mesh(name=name, vertices=verts, faces=faces, T_cam_mesh=T_cam_mesh)

    def observed_points(self, capture: Capture, mask: np.ndarray, K: np.ndarray, name: str) -> np.ndarray:
        o3d = open3d()

        o = self.opts
        st = capture.stereo
        if st.left.shape != st.right.shape:
            raise MeshError(f"mesh=stereo: the stereo images differ in size ({st.left.shape} vs {st.right.shape})")
        d = self.disparity(capture)
        if o.erode_px:
            mask = cv2.erode(mask.astype(np.uint8), np.ones((2 * o.erode_px + 1,) * 2, np.uint8)) > 0
        v, u = np.nonzero(mask & (d > 1.0))
        if len(u) < o.min_points:
            raise MeshError(f"mesh=stereo: only {len(u)} pixels of '{name}' have a stereo match "
                            f"(need {o.min_points}); is it hidden, or out of the right image?")
        z = K[0, 0] * st.baseline / d[v, u]
        pts = np.column_stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(o.voxel)
        cloud, _ = cloud.remove_statistical_outlier(nb_neighbors=max(o.outlier_neighbours, 2), std_ratio=o.outlier_std)
        return np.asarray(cloud.points)

    def disparity(self, capture: Capture) -> np.ndarray:
        if getattr(self, "_for", None) is not capture:  # both objects come from one stereo pair
            self._for, self._disp = capture, disparity(capture.stereo.left, capture.stereo.right,
                                                       self.opts.num_disparities, self.opts.block_size)
        return self._disp

    def depth_of(self, capture: Capture, mask: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The stereo depth (m) on the mask, 0 elsewhere: speckles (off their 5 x 5 median by more than
        ``speckle`` metres) and unmatched pixels are filled in from their neighbours (Telea inpainting),
        since a hole would leave the solid uncarved there and a speckle would cut into it."""
        d = self.disparity(capture)
        z = np.zeros(d.shape, dtype=np.float32)
        ok = mask & (d > 1.0)
        z[ok] = K[0, 0] * capture.stereo.baseline / d[ok]
        med = cv2.medianBlur(z, 5)
        bad = mask & ((z <= 0) | (np.abs(z - med) > self.opts.speckle))
        if bad.any() and (mask & ~bad).any():
            z = cv2.inpaint(np.where(bad, 0, z).astype(np.float32), bad.astype(np.uint8), 3, cv2.INPAINT_TELEA)
        return np.where(mask, z, 0).astype(np.float64)

    @staticmethod
    def mesh_frame(pts: np.ndarray, up: np.ndarray, c: float) -> np.ndarray:
        """T_cam_mesh: z = up, x = the horizontal viewing direction, origin at the footprint centre."""
        view = pts.mean(0) / np.linalg.norm(pts.mean(0))
        x = view - (view @ up) * up
        x /= np.linalg.norm(x)
        y = np.cross(up, x)
        R = np.column_stack([x, y, up])
        flat = (pts - np.outer(pts @ up + c, up)) @ R  # on the plane, in (x, y, .) coordinates
        lo, hi = flat.min(0), flat.max(0)
        centre_xy = 0.5 * (lo[:2] + hi[:2])
        origin = R @ np.array([centre_xy[0], centre_xy[1], 0.0])
        origin = origin - (origin @ up + c) * up  # on the plane
        return se3.make(R, origin)
