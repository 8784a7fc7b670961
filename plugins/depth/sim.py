"""depth=sim: the stand-in for a monocular video-depth model. Re-renders metric depth from a sim video's
hidden truth at the video's own frame times, then hands back what a monocular video-depth model gives:
RELATIVE disparity ``a / depth + c`` with an unknown scale ``a`` and shift ``c`` per video, which
calibration (eq. 3.1) must undo, and that model's errors:

* a smooth spatial bias: the disparity times ``1 + bias * field(u, v)``, a sum of a few random
  low-frequency waves fixed to the image, in [-1, 1];
* temporal jitter: each frame's scale and shift off by ``jitter`` (relative std), as a per-frame model
  smoothed over time drifts;
* wrong values at depth edges: within ``edge_px`` of a depth discontinuity the disparity is smeared
  across it (flying pixels between object and background);
* small per-pixel noise (``noise``, relative std).
0 stays 0 where depth is invalid."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plugins.sim.replay import frame_states, replay_world, require_truth
from registry.artifacts import DepthVideo, Video
from registry.contracts import DepthPlugin
from registry.options import check


class SimDepth(DepthPlugin):
    version = "3"

    @dataclass(frozen=True)
    class Options:
        noise: float = 0.003  # per-pixel multiplicative noise (std) on the disparity
        bias: float = 0.02  # amplitude of the smooth spatial bias (relative disparity)
        jitter: float = 0.005  # per-frame relative error of the scale and the shift (std)
        edge_px: int = 2  # pixels beside a depth edge whose disparity is smeared across it
        seed: int = 0
        truth_every: int = 8  # every n-th frame's metric depth kept in the hidden record (AbsRel); 0: none

        def __post_init__(self):
            for k in ("noise", "bias", "jitter", "edge_px", "truth_every"):
                check(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")

    def metric(self, video: Video) -> np.ndarray:
        """True metric z-depth (T x H x W float32, 0 invalid) at every frame of ``video``."""
        world = replay_world(video)
        _, g, tg, effects = frame_states(video)
        out = np.empty(video.frames.shape[:3], dtype=np.float32)
        for k in range(len(g)):
            world.set_pose("target", tg[k])
            world.set_pose("grasp", g[k])
            out[k] = world.render_depth(effects=effects[k])
        return out

    def estimate(self, video: Video) -> DepthVideo:
        tr = require_truth(video, "depth=sim")
        o = self.opts
        depth = self.metric(video)
        rng = np.random.default_rng(np.random.SeedSequence(
            [o.seed, int(video.scene), int(tr.get("seed", 0)), len(video.frames)]))
        a = float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))
        c = float(rng.uniform(0.0, 0.5) * a)
        field = 1.0 + o.bias * smooth_field(depth.shape[1:], rng)
        disp = np.zeros_like(depth)
        for k in range(len(depth)):
            valid = depth[k] > 0
            a_k = a * (1.0 + o.jitter * rng.standard_normal())
            c_k = c * (1.0 + o.jitter * rng.standard_normal())
            d = np.zeros_like(depth[k])
            d[valid] = (a_k / depth[k][valid] + c_k) * field[valid]
            d = smear_edges(d, depth[k], o.edge_px)
            noise = 1.0 + o.noise * rng.standard_normal(size=d.shape).astype(np.float32)
            disp[k] = np.where(valid, d * noise, 0.0)
        truth = {"scale": a, "shift": c}
        if o.truth_every > 0:
            truth["depth_frames"] = np.arange(0, len(depth), o.truth_every)
            truth["depth"] = depth[:: o.truth_every]
        return DepthVideo(depth=disp.astype(np.float32), kind="relative_disparity", truth=truth)


def smooth_field(shape: tuple[int, int], rng: np.random.Generator, waves: int = 4) -> np.ndarray:
    """A random low-frequency field over the image, in [-1, 1] (at most one period across it)."""
    H, W = shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    f = np.zeros((H, W), dtype=np.float32)
    for _ in range(waves):
        kx, ky = rng.uniform(-1, 1, size=2) * 2 * np.pi / np.array([W, H])
        f += np.cos(kx * u + ky * v + rng.uniform(0, 2 * np.pi)).astype(np.float32)
    return f / waves


def smear_edges(disp: np.ndarray, depth: np.ndarray, px: int) -> np.ndarray:
    """Within ``px`` of a depth discontinuity (> 2 cm between neighbours), the disparity blurred across it."""
    if px <= 0:
        return disp
    jump = np.zeros(depth.shape, dtype=bool)
    jump[:, 1:] |= np.abs(np.diff(depth, axis=1)) > 0.02
    jump[1:, :] |= np.abs(np.diff(depth, axis=0)) > 0.02
    near = cv2.dilate(jump.astype(np.uint8), np.ones((2 * px + 1,) * 2, np.uint8)) > 0
    # averaged over the valid neighbours only: the void beyond the table (no depth) is not a value
    valid = (depth > 0).astype(np.float32)
    k = (2 * px + 1, 2 * px + 1)
    blurred = cv2.blur(disp * valid, k) / np.maximum(cv2.blur(valid, k), 1e-6)
    return np.where(near & (depth > 0), blurred, disp)
