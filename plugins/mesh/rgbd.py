"""mesh=rgbd: ``mesh=stereo``'s solid (carving, the mirror about the vertical plane through the visible rim,
marching cubes), with the seen surface taken from the capture's own RGB-D depth of the stereo scene (an
RGB-D camera's depth: a ZED's is itself computed from its stereo pair) instead of our SGBM disparity.

Why both: SGBM finds nothing to match on a uniformly coloured face (the sim's objects have no texture, and
many real ones have little), so the stereo surface is wrong where it matters most for tracking, on the
object's large flat faces; the camera's depth does not depend on texture. Pixels without RGB-D depth
(holes at edges, shiny or dark surfaces on a real sensor) fall back to the stereo disparity."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plugins.common.o3d import open3d
from plugins.mesh.stereo import MeshError, StereoMesh
from registry.artifacts import Capture
from registry.options import check


class RgbdMesh(StereoMesh):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        erode_px: int = 2  # mask edge pixels dropped
        voxel: float = 0.003  # metres (points and the solid's grid)
        outlier_neighbours: int = 20  # statistical outlier removal: neighbours ...
        outlier_std: float = 2.0  # ... and the spread beyond which a point goes
        rim_quantile: float = 0.85  # the mirror plane runs through the points this far out to either side
        max_faces: int = 4000  # the surface is decimated to at most this many triangles
        min_points: int = 200  # fewer: no mesh (the object is hidden)
        carve_tol: float = 0.003  # metres: how far in front of the seen surface a voxel may still be solid
        num_disparities: int = 128  # the stereo fallback's SGBM search range (pixels without depth)
        block_size: int = 5
        speckle: float = 0.01

        def __post_init__(self):
            check(self.voxel > 0, "voxel", f"must be > 0 (metres), got {self.voxel}")
            check(0.5 <= self.rim_quantile <= 1.0, "rim_quantile", f"must be in [0.5, 1], got {self.rim_quantile}")
            check(self.max_faces >= 100, "max_faces", f"must be >= 100, got {self.max_faces}")
            for k in ("erode_px", "outlier_neighbours", "min_points"):
                check(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")

    def depth_of(self, capture: Capture, mask: np.ndarray, K: np.ndarray) -> np.ndarray:
        """The RGB-D depth (m) on the mask, the stereo depth where it has none, 0 elsewhere."""
        rgbd = capture.scenes[capture.stereo_scene].depth.astype(np.float64)
        if rgbd.shape != mask.shape:
            raise MeshError(f"mesh=rgbd: the capture's depth is {rgbd.shape} but its stereo image {mask.shape}")
        hole = mask & ~(rgbd > 0)
        z = np.where(mask & (rgbd > 0), rgbd, 0.0)
        if hole.any():
            z = np.where(hole, super().depth_of(capture, mask, K), z)
        return z

    def observed_points(self, capture: Capture, mask: np.ndarray, K: np.ndarray, name: str) -> np.ndarray:
        o3d = open3d()

        o = self.opts
        if o.erode_px:
            mask = cv2.erode(mask.astype(np.uint8), np.ones((2 * o.erode_px + 1,) * 2, np.uint8)) > 0
        z = self.depth_of(capture, mask, K)
        v, u = np.nonzero(z > 0)
        if len(u) < o.min_points:
            raise MeshError(f"mesh=rgbd: only {len(u)} pixels of '{name}' have depth (need {o.min_points}); "
                            "is it hidden?")
        zz = z[v, u]
        pts = np.column_stack([(u - K[0, 2]) * zz / K[0, 0], (v - K[1, 2]) * zz / K[1, 1], zz])
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(o.voxel)
        cloud, _ = cloud.remove_statistical_outlier(nb_neighbors=max(o.outlier_neighbours, 2), std_ratio=o.outlier_std)
        return np.asarray(cloud.points)
