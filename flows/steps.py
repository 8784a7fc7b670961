"""The fixed steps of the pipeline: plain functions with config, no plugin alternatives.

calibrate (the seed's eq. 3.1) -> relative trajectory -> keyframes -> progress labels.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from registry import se3
from registry.artifacts import Demo, DepthVideo, PoseTrack


class StepError(ValueError):
    """Bad input to a fixed step; the message names the step and the input."""


def fit_disparity(relative: np.ndarray, metric: np.ndarray) -> tuple[float, float, int]:
    """Least squares for ``1 / d_metric = b + s * d_relative`` over pixels where both are valid.

    Returns (s, b, number of pixels used)."""
    valid = (relative > 0) & (metric > 0) & np.isfinite(relative) & np.isfinite(metric)
    n = int(valid.sum())
    if n < 100:
        raise StepError(f"calibrate: only {n} pixels have both a reference and a predicted depth; "
                        "is the capture's depth empty or the video's first frame not the captured scene?")
    A = np.stack([relative[valid], np.ones(n)], axis=1).astype(np.float64)
    y = 1.0 / metric[valid].astype(np.float64)
    (s, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    return float(s), float(b), n


def calibrate(depth: DepthVideo, reference: np.ndarray, max_depth: float = 5.0) -> tuple[DepthVideo, dict]:
    """Metric depth for the whole video from a fit on its first frame against the captured depth."""
    if depth.kind == "metric":
        return depth, {"scale": 1.0, "shift": 0.0, "pixels": 0}
    if depth.depth.shape[1:] != reference.shape:
        raise StepError(f"calibrate: video depth is {depth.depth.shape[1:]} but the captured depth is "
                        f"{reference.shape}")
    s, b, n = fit_disparity(depth.depth[0], reference)
    disparity = b + s * depth.depth.astype(np.float64)
    with np.errstate(divide="ignore"):
        metric = np.where((depth.depth > 0) & (disparity > 1.0 / max_depth), 1.0 / disparity, 0.0)
    return DepthVideo(depth=metric.astype(np.float32), kind="metric", truth=depth.truth), {
        "scale": s, "shift": b, "pixels": n}


def relative_trajectory(track: PoseTrack, grasp: str, target: str) -> np.ndarray:
    """The grasped object's poses in the target's FIRST-frame pose: T_target0_grasp(t)."""
    for name in (grasp, target):
        if name not in track.poses:
            raise StepError(f"relative trajectory: the track has no object '{name}' "
                            f"(it has {', '.join(track.poses) or 'none'})")
    T_cam_target0 = track.poses[target][0]
    return se3.inv(T_cam_target0)[None] @ track.poses[grasp]


def keyframes(T: np.ndarray, trans: float = 0.05, rot_deg: float = 20.0, still: float = 1e-3) -> np.ndarray:
    """PerAct/SPOT keyframes: the first frame; a frame whose displacement from the last kept one exceeds
    ``trans`` metres or ``rot_deg`` degrees; a frame where the motion stops (speed drops below ``still``
    metres per frame after moving); and the final frame."""
    speed = np.r_[0.0, np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)]
    keep = [0]
    for i in range(1, len(T)):
        dt, dr = se3.distance(T[keep[-1]], T[i])
        stopped = speed[i] < still <= speed[i - 1]
        if dt >= trans or np.degrees(dr) >= rot_deg or (stopped and dt > 0.25 * trans):
            keep.append(i)
    if keep[-1] != len(T) - 1:
        last_dt, last_dr = se3.distance(T[keep[-1]], T[-1])
        if len(keep) > 1 and last_dt < 0.01 and np.degrees(last_dr) < 2.0:
            keep[-1] = len(T) - 1  # nearly the same pose: the final frame replaces it
        else:
            keep.append(len(T) - 1)
    return np.asarray(keep, dtype=np.int64)


def progress_labels(n_keyframes: int) -> np.ndarray:
    """Task-completion percentage of each keyframe: 0 at the start, 1 at the last."""
    if n_keyframes < 2:
        return np.ones(n_keyframes)
    return np.linspace(0.0, 1.0, n_keyframes)


def make_demo(scene: int, track: PoseTrack, grasp: str, target: str, key_cfg: dict, truth=None) -> Demo:
    T = relative_trajectory(track, grasp, target)
    valid = track.valid[grasp] & track.valid[target]
    T = T[valid] if valid.any() else T
    k = keyframes(T, **key_cfg)
    return Demo(scene=scene, fps=track.fps, T_target_grasp=T, keyframes=k, progress=progress_labels(len(k)),
                truth=truth)


def rotation_deg(Ta: np.ndarray, Tb: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(Ta[:3, :3].T @ Tb[:3, :3]).magnitude()))
