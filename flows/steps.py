"""The fixed steps of the pipeline: plain functions with config, no plugin alternatives.

calibrate (the seed's eq. 3.1) -> relative trajectory -> keyframes -> progress labels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from registry import se3
from registry.artifacts import Demo, DepthVideo, FilterVerdict, PoseTrack
from registry.options import InputError, check


class StepError(InputError):
    """Bad input to a fixed step; the message names the step and the input."""


# -- the fixed steps' configs (``conf/train.yaml``), declared once ---------------------------------------
@dataclass(frozen=True)
class CalibrateConfig:
    max_depth: float = 5.0  # metres; farther calibrated depth is treated as invalid

    def __post_init__(self):
        check(self.max_depth > 0, "max_depth", f"must be > 0, got {self.max_depth}")


@dataclass(frozen=True)
class KeyframeConfig:
    trans: float = 0.05  # a new keyframe when the object moved this far (m) ...
    rot_deg: float = 20.0  # ... or turned this much
    still: float = 1e-3  # metres per frame (of the smoothed track) below which the object counts as stopped
    smooth: int = 9  # frames the track's speed is averaged over (tracking jitter is not motion)

    def __post_init__(self):
        for k in ("trans", "rot_deg", "still"):
            check(getattr(self, k) > 0, k, f"must be > 0, got {getattr(self, k)}")
        check(self.smooth >= 1, "smooth", f"must be >= 1, got {self.smooth}")


@dataclass(frozen=True)
class EvalConfig:
    episodes: int = 20  # held-out initial scenes, never among the demo scenes
    seed: int = 0  # draws the held-out scenes (another seed, another set) and the policy's noise
    record_video: bool = True  # one rollout video (the first episode) goes to MLflow

    def __post_init__(self):
        check(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")
        check(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")


def kept(demos: list[Demo], verdict: FilterVerdict) -> list[Demo]:
    """The demonstrations the filter kept; at least two, or there is nothing to learn from."""
    out = [d for d, k in zip(demos, verdict.keep) if k]
    if len(out) < 2:
        raise StepError(f"filter: only {len(out)} of {len(demos)} demonstrations survived "
                        f"({'; '.join(r for r in verdict.reasons if r)}); nothing to train on")
    return out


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


def keyframes(T: np.ndarray, trans: float = 0.05, rot_deg: float = 20.0, still: float = 1e-3,
              smooth: int = 9) -> np.ndarray:
    """PerAct/SPOT keyframes: the first frame; a frame whose displacement from the last kept one exceeds
    ``trans`` metres or ``rot_deg`` degrees; a frame where the motion stops; and the final frame.

    "Stops" is judged on the speed of the track smoothed over ``smooth`` frames: the smoothed speed falls
    below ``still`` metres per frame after having been above twice that, so a tracker's millimetre jitter
    on a still object neither starts nor stops a motion."""
    speed = smoothed_speed(T[:, :3, 3], smooth)
    keep, moving = [0], False
    for i in range(1, len(T)):
        dt, dr = se3.distance(T[keep[-1]], T[i])
        moving = moving or speed[i] > 2 * still
        stopped = moving and speed[i] < still
        if stopped:
            moving = False
        if dt >= trans or np.degrees(dr) >= rot_deg or (stopped and dt > 0.25 * trans):
            keep.append(i)
    if keep[-1] != len(T) - 1:
        last_dt, last_dr = se3.distance(T[keep[-1]], T[-1])
        if len(keep) > 1 and last_dt < 0.01 and np.degrees(last_dr) < 2.0:
            keep[-1] = len(T) - 1  # nearly the same pose: the final frame replaces it
        else:
            keep.append(len(T) - 1)
    return np.asarray(keep, dtype=np.int64)


def smoothed_speed(p: np.ndarray, window: int) -> np.ndarray:
    """Metres per frame of positions ``p`` (T x 3) after a centred moving average over ``window`` frames."""
    if window > 1 and len(p) > window:
        kernel = np.ones(window) / window
        pad = np.pad(p, ((window // 2, window - 1 - window // 2), (0, 0)), mode="edge")
        p = np.stack([np.convolve(pad[:, k], kernel, mode="valid") for k in range(3)], axis=1)
    return np.r_[0.0, np.linalg.norm(np.diff(p, axis=0), axis=1)]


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
