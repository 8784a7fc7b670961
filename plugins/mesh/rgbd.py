"""mesh=rgbd: ``mesh=stereo``'s solid (carving, the mirror about the vertical plane through the visible rim,
marching cubes), with the seen surface taken from the capture's own RGB-D depth of the stereo scene (an
RGB-D camera's depth: a ZED's is itself computed from its stereo pair) instead of our SGBM disparity.

Why both: SGBM finds nothing to match on a uniformly coloured face (the sim's objects have no texture, and
many real ones have little), so the stereo surface is wrong where it matters most for tracking, on the
object's large flat faces; the camera's depth does not depend on texture. Pixels without RGB-D depth
(holes at edges, shiny or dark surfaces on a real sensor) fall back to the stereo disparity."""
from __future__ import annotations

import cv2
import numpy as np

from plugins.common.o3d import open3d
from plugins.mesh.stereo import MeshError, StereoMesh
from registry.artifacts import Capture


class RgbdMesh(StereoMesh):
    version = "3"

    # the same options as mesh=stereo: its SGBM settings serve the pixels the RGB-D depth has no value for
    Options = StereoMesh.Options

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
