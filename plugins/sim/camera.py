"""The world's camera geometry. Cameras are handed out in the OpenCV convention (x right, y down,
z forward); MuJoCo cameras look along -z with y up. The conversion happens here (``mj_camera_pose``),
once, and nowhere else."""
from __future__ import annotations

import numpy as np

from registry import se3

DEFAULT_CAMERA = {"pos": [0.5, -0.8, 0.5], "lookat": [0.5, 0.02, 0.12], "fovy": 60.0}
R_MJ_CV = np.diag([1.0, -1.0, -1.0])  # R_cv_mj: MuJoCo camera axes in the OpenCV camera frame


def look_at(pos, lookat) -> np.ndarray:
    """``T_world_cam`` (OpenCV) of a camera at ``pos`` looking at ``lookat`` with world z up."""
    pos, lookat = np.asarray(pos, float), np.asarray(lookat, float)
    z = lookat - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return se3.make(np.stack([x, y, z], axis=1), pos)


def intrinsics(fovy_deg: float, width: int, height: int) -> np.ndarray:
    """K of a MuJoCo camera (square pixels, pixel centres at integer coordinates)."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def mj_camera_pose(T_world_cv: np.ndarray) -> np.ndarray:
    """The MuJoCo camera pose (looking along -z, y up) of an OpenCV camera pose."""
    T = T_world_cv.copy()
    T[:3, :3] = T_world_cv[:3, :3] @ R_MJ_CV
    return T
