import numpy as np
import pytest

from flows import steps
from registry import se3
from registry.artifacts import DepthVideo, PoseTrack


def test_calibration_recovers_scale_and_shift_in_disparity():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 2.0, size=(3, 40, 50)).astype(np.float32)
    depth[:, :5] = 0  # invalid rows
    s_true, b_true = 2.5, 0.3
    rel = np.where(depth > 0, (1 / np.maximum(depth, 1e-6) - b_true) / s_true, 0).astype(np.float32)
    out, fit = steps.calibrate(DepthVideo(rel, "relative_disparity"), depth[0], grid=0, trim=0.0)  # eq. 3.1
    assert fit["scale"] == pytest.approx(s_true, rel=1e-4)
    assert fit["shift"] == pytest.approx(b_true, abs=1e-4)
    assert np.allclose(out.depth, depth, atol=1e-4)
    assert (out.depth[:, :5] == 0).all()


def test_calibration_follows_per_frame_drift_and_a_smooth_bias():
    """A still scene whose relative disparity drifts in scale and shift from frame to frame, under a smooth
    spatial bias: every frame comes back metric (the plain fit of frame 0 alone would be off on the others)."""
    rng = np.random.default_rng(1)
    H, W = 60, 80
    v, u = np.mgrid[0:H, 0:W]
    base = (0.8 + 0.4 * v / H + 0.05 * rng.standard_normal((H, W))).astype(np.float32)
    depth = np.repeat(base[None], 4, axis=0)
    field = 1.0 + 0.02 * np.cos(2 * np.pi * u / W)
    rel = np.stack([(a / depth[k] + c) * field for k, (a, c) in enumerate([(1.0, 0.2), (1.03, 0.19),
                                                                           (0.97, 0.22), (1.05, 0.18)])])
    robust, _ = steps.calibrate(DepthVideo(rel.astype(np.float32), "relative_disparity"), depth[0])
    plain, _ = steps.calibrate(DepthVideo(rel.astype(np.float32), "relative_disparity"), depth[0], grid=0, trim=0.0)
    err = lambda out: np.abs(out.depth[1:] - depth[1:]).mean() / depth.mean()  # noqa: E731
    assert err(robust) < 0.004 and err(plain) > 3 * err(robust), (err(robust), err(plain))


def test_calibration_rejects_empty_reference():
    rel = np.ones((2, 20, 20), np.float32)
    with pytest.raises(steps.StepError, match="calibrate"):
        steps.calibrate(DepthVideo(rel, "relative_disparity"), np.zeros((20, 20), np.float32))


def _arc(n=161):
    s = np.linspace(0, 1, n)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = 0.3 * (1 - s)
    T[:, 2, 3] = 0.25 * np.sin(np.pi * s)
    return T


def test_keyframes_follow_thresholds_and_keep_the_last_frame():
    T = _arc()
    k = steps.keyframes(T, trans=0.05, rot_deg=20)
    assert k[0] == 0 and k[-1] == len(T) - 1
    gaps = [se3.distance(T[a], T[b])[0] for a, b in zip(k[:-1], k[1:])]
    assert all(g <= 0.07 for g in gaps)
    assert all(g >= 0.045 for g in gaps[:-1])
    p = steps.progress_labels(len(k))
    assert p[0] == 0 and p[-1] == 1 and np.all(np.diff(p) > 0)


def test_relative_trajectory_is_in_the_targets_first_frame():
    T_cam_target = se3.trans(0.1, 0.2, 1.0) @ se3.rot("z", 0.5)
    rel_true = _arc()
    track = PoseTrack(fps=32, poses={"g": T_cam_target[None] @ rel_true,
                                     "t": np.repeat(T_cam_target[None], len(rel_true), 0)},
                      valid={"g": np.ones(len(rel_true), bool), "t": np.ones(len(rel_true), bool)})
    assert np.allclose(steps.relative_trajectory(track, "g", "t"), rel_true)
    with pytest.raises(steps.StepError, match="no object 'x'"):
        steps.relative_trajectory(track, "x", "t")


def test_keyframes_ignore_tracking_jitter():
    """A slow move (1.5 mm per frame) tracked with 2 mm of noise gives the clean track's keyframes, give or
    take a frame or two (the previous per-frame "stopped" rule added 1 to 3 keyframes mid-move)."""
    n = 200
    s = np.r_[np.zeros(20), np.linspace(0, 1, 100), np.ones(80)]
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = 0.15 * s
    clean = steps.keyframes(T)
    for seed in range(3):
        noisy = T.copy()
        noisy[:, :3, 3] += np.random.default_rng(seed).normal(scale=0.002 / np.sqrt(3), size=(n, 3))
        jittered = steps.keyframes(noisy)
        assert len(clean) == len(jittered) and np.abs(clean - jittered).max() <= 3, (clean, jittered)
