"""Synthetic relative demonstrations: an arched carry from a scattered start to a fixed goal."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from plugins.policy.dataset import keyframe_indices
from registry.artifacts import Demo
from registry.se3 import make

GOAL = make(np.eye(3), [0.0, 0.0, 0.015])
PEAK = 0.25


def start_pose(rng: np.random.Generator) -> np.ndarray:
    xyz = [rng.uniform(-0.2, 0.2), rng.uniform(-0.3, -0.1), 0.0]
    return make(Rotation.from_euler("z", rng.uniform(-np.pi / 2, np.pi / 2)), xyz)


def trajectory(T_start: np.ndarray, n: int = 120) -> np.ndarray:
    """Dense poses: up to PEAK metres and over to the goal; yaw turns smoothly to the goal's."""
    s = np.linspace(0.0, 1.0, n)
    p0, p1 = T_start[:3, 3], GOAL[:3, 3]
    xy = p0[None, :2] + (p1 - p0)[None, :2] * (3 * s**2 - 2 * s**3)[:, None]
    z = p0[2] + (p1[2] - p0[2]) * s + (PEAK - 0.5 * (p0[2] + p1[2])) * np.sin(np.pi * s) ** 1.5
    yaw0 = Rotation.from_matrix(T_start[:3, :3]).as_euler("zyx")[0]
    yaw = yaw0 * (1.0 - np.clip(1.4 * s, 0.0, 1.0)) ** 2
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_euler("z", yaw[:, None]).as_matrix()
    T[:, :3, 3] = np.column_stack([xy, z])
    return T


def make_demo(T_start: np.ndarray, scene: int = 0) -> Demo:
    T = trajectory(T_start)
    kf = keyframe_indices(T, 0.05, 20.0)
    return Demo(scene=scene, fps=32.0, T_target_grasp=T, keyframes=kf, progress=np.linspace(0, 1, len(kf)))


def make_demos(n: int = 12, seed: int = 0) -> list[Demo]:
    rng = np.random.default_rng(seed)
    return [make_demo(start_pose(rng), i) for i in range(n)]
