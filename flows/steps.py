"""The fixed steps of the pipeline: plain functions with config, no plugin alternatives.

calibrate (the seed's eq. 3.1) -> relative trajectory -> keyframes -> progress labels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from registry import se3
from registry.artifacts import Demo, DepthCalibration, DepthVideo, FilterVerdict, PoseTrack
from registry.options import InputError, check


class StepError(InputError):
    """Bad input to a fixed step; the message names the step and the input."""


# -- the fixed steps' configs (``conf/train.yaml``), declared once ---------------------------------------
@dataclass(frozen=True)
class CalibrateConfig:
    max_depth: float = 5.0  # metres; farther calibrated depth is treated as invalid
    grid: int = 6  # control points per side of the smooth scale map (0: the seed's single scale)
    trim: float = 0.3  # share of the worst-fitting pixels dropped (edges, what moved); 0: plain least squares

    def __post_init__(self):
        check(self.max_depth > 0, "max_depth", f"must be > 0, got {self.max_depth}")
        check(self.grid == 0 or self.grid >= 2, "grid", f"must be 0 or >= 2, got {self.grid}")
        check(0.0 <= self.trim < 0.9, "trim", f"must be in [0, 0.9), got {self.trim}")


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


def fit_disparity(relative: np.ndarray, metric: np.ndarray, grid: int = 0, trim: float = 0.0
                  ) -> tuple[np.ndarray, int]:
    """Least squares for ``1 / d_metric = b + s(u, v) * d_relative`` over pixels where both are valid.

    ``grid = 0`` is the seed's eq. 3.1 (one scale ``s``); ``grid = n`` lets the scale vary smoothly, as a
    bilinear spline on n x n control points (a monocular model's smooth spatial bias), kept near one scale
    by a small ridge. ``trim`` drops that share of the worst residuals and fits again (flying pixels at
    edges, anything that changed between the capture and the frame). Returns (the spline's coefficients
    then b, pixels kept)."""
    valid = (relative > 0) & (metric > 0) & np.isfinite(relative) & np.isfinite(metric)
    n = int(valid.sum())
    if n < 100:
        raise StepError(f"calibrate: only {n} pixels have both a reference and a predicted depth; "
                        "is the capture's depth empty or the video's first frame not the captured scene?")
    v, u = np.nonzero(valid)
    step = max(1, n // 40000)
    v, u = v[::step], u[::step]
    r = relative[v, u].astype(np.float64)
    y = 1.0 / metric[v, u].astype(np.float64)
    H, W = relative.shape
    basis = spline_basis(u, v, W, H, grid)  # N x K
    A = np.column_stack([basis * r[:, None], np.ones(len(r))])
    keep = np.ones(len(r), dtype=bool)
    for _ in range(3 if trim > 0 else 1):
        coef = ridge(A[keep], y[keep], n_scale=basis.shape[1])
        res = np.abs(A @ coef - y)
        if trim > 0:
            keep = res <= np.quantile(res, 1.0 - trim)
    return coef, int(keep.sum())


def scale_map(coef: np.ndarray, grid: int, H: int, W: int) -> np.ndarray:
    """The fitted scale at every pixel (H x W) from the spline's coefficients."""
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    return (spline_basis(uu.ravel(), vv.ravel(), W, H, grid) @ coef[:-1]).reshape(H, W)


def spline_basis(u: np.ndarray, v: np.ndarray, W: int, H: int, n: int) -> np.ndarray:
    """Bilinear hat functions on an n x n grid over the image (n = 0: one constant)."""
    if n < 2:
        return np.ones((len(u), 1))
    gx = np.clip(u / (W - 1) * (n - 1), 0, n - 1)
    gy = np.clip(v / (H - 1) * (n - 1), 0, n - 1)
    hx = np.maximum(0.0, 1.0 - np.abs(gx[:, None] - np.arange(n)[None]))
    hy = np.maximum(0.0, 1.0 - np.abs(gy[:, None] - np.arange(n)[None]))
    return (hy[:, :, None] * hx[:, None, :]).reshape(len(u), n * n)


def ridge(A: np.ndarray, y: np.ndarray, n_scale: int, lam: float = 1e-3) -> np.ndarray:
    """Least squares with the scale coefficients pulled towards their common mean (not towards 0)."""
    # the hats sum to one, so their columns summed are the plain relative values: the one-scale fit
    s0 = np.linalg.lstsq(np.column_stack([A[:, :n_scale].sum(1), A[:, -1]]), y, rcond=None)[0]
    if n_scale == 1:
        return s0
    w = lam * np.sqrt(len(y))
    prior = np.hstack([np.eye(n_scale), np.zeros((n_scale, 1))]) * w
    coef, *_ = np.linalg.lstsq(np.vstack([A, prior]), np.r_[y, np.full(n_scale, s0[0] * w)], rcond=None)
    return coef


def align_to_first(relative: np.ndarray, first: np.ndarray, trim: float) -> tuple[float, float]:
    """The affine map ``alpha * relative + beta`` of a frame onto the first frame's relative values (a
    per-frame model's scale and shift drift), fitted on the pixels that did not change (the worst ``trim``
    share dropped). The identity when too few pixels overlap."""
    valid = (relative > 0) & (first > 0)
    if valid.sum() < 100:
        return 1.0, 0.0
    a, b = relative[valid][::8].astype(np.float64), first[valid][::8].astype(np.float64)
    keep = np.ones(len(a), dtype=bool)
    for _ in range(3):
        (alpha, beta), *_ = np.linalg.lstsq(np.column_stack([a[keep], np.ones(keep.sum())]), b[keep], rcond=None)
        res = np.abs(alpha * a + beta - b)
        keep = res <= np.quantile(res, 1.0 - trim) if trim > 0 else keep
    return float(alpha), float(beta)


def fit_calibration(depth: DepthVideo, reference: np.ndarray, max_depth: float = 5.0, grid: int = 6,
                    trim: float = 0.3) -> DepthCalibration:
    """Eq. 3.1 on the video's first frame against the captured depth (with a smooth scale map when
    ``grid`` > 0), and each later frame's alignment to the first on its unchanged pixels (with ``trim``
    > 0; the identity otherwise)."""
    if depth.kind == "metric":
        return DepthCalibration(kind="metric", max_depth=max_depth)
    if depth.depth.shape[1:] != reference.shape:
        raise StepError(f"calibrate: video depth is {depth.depth.shape[1:]} but the captured depth is "
                        f"{reference.shape}")
    rel = depth.depth
    coef, n = fit_disparity(rel[0], reference, grid, trim)
    align = np.array([(1.0, 0.0) if k == 0 or trim <= 0 else align_to_first(rel[k], rel[0], trim)
                      for k in range(len(rel))], dtype=np.float64)
    return DepthCalibration(kind=depth.kind, grid=grid, coef=coef, align=align, max_depth=max_depth, pixels=n)


def calibrated(fit: DepthCalibration, depth: DepthVideo, reference: np.ndarray) -> DepthVideo:
    """The metric depth of ``depth`` under its fit. Frame 0 shows the captured scene, so it takes the
    captured depth where that is valid (what the tracker registers on)."""
    if fit.kind == "metric":
        return depth
    rel = depth.depth
    if fit.align is None or len(fit.align) != len(rel):
        raise StepError(f"calibrate: the fit is of a {0 if fit.align is None else len(fit.align)}-frame video, "
                        f"the depth has {len(rel)} frames")
    # float32 throughout: the stored depth is exact to 0.1% only and a float64 pass per frame cost twice the time
    scale = scale_map(fit.coef, fit.grid, *rel.shape[1:]).astype(np.float32)
    b, near = np.float32(fit.coef[-1]), np.float32(1.0 / fit.max_depth)
    metric = np.zeros(rel.shape, dtype=np.float32)
    for k, (alpha, beta) in enumerate(fit.align):
        r = rel[k] if k == 0 or (alpha, beta) == (1.0, 0.0) else np.float32(alpha) * rel[k] + np.float32(beta)
        disparity = b + scale * r
        np.divide(1.0, disparity, out=metric[k], where=(rel[k] > 0) & (r > 0) & (disparity > near))
    metric[0] = np.where(reference > 0, reference, metric[0])
    return DepthVideo(depth=metric, kind="metric", truth=depth.truth)


def calibrate(depth: DepthVideo, reference: np.ndarray, max_depth: float = 5.0, grid: int = 6,
              trim: float = 0.3) -> tuple[DepthVideo, dict]:
    """Metric depth for the whole video (``fit_calibration`` then ``calibrated``), and the fit's summary."""
    fit = fit_calibration(depth, reference, max_depth, grid, trim)
    return calibrated(fit, depth, reference), {"scale": fit.scale, "shift": fit.shift, "pixels": fit.pixels}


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
    """The frames where both objects are tracked (all of them if none is), their keyframes and progress."""
    T = relative_trajectory(track, grasp, target)
    valid = track.valid[grasp] & track.valid[target]
    frames = np.flatnonzero(valid) if valid.any() else np.arange(len(T))
    T = T[frames]
    k = keyframes(T, **key_cfg)
    return Demo(scene=scene, fps=track.fps, T_target_grasp=T, keyframes=k, progress=progress_labels(len(k)),
                truth=truth, frames=frames)


def rotation_deg(Ta: np.ndarray, Tb: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(Ta[:3, :3].T @ Tb[:3, :3]).magnitude()))
