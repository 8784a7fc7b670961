"""depth=sim: the stand-in for a monocular video-depth model. Re-renders metric depth from a sim video's
hidden truth at the video's own frame times, then hands back RELATIVE disparity ``a / depth + c`` with an
unknown scale ``a`` and shift ``c`` per video and multiplicative noise (0 stays 0 where depth is
invalid), which calibration (eq. 3.1) must undo."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.sim.replay import frame_states, replay_world, require_truth
from registry.artifacts import DepthVideo, Video
from registry.contracts import DepthPlugin
from registry.options import check


class SimDepth(DepthPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        noise: float = 0.01  # multiplicative noise (std) on the disparity
        seed: int = 0
        truth_every: int = 8  # every n-th frame's metric depth kept in the hidden record (AbsRel); 0: none

        def __post_init__(self):
            check(self.noise >= 0, "noise", f"must be >= 0, got {self.noise}")
            check(self.truth_every >= 0, "truth_every", f"must be >= 0, got {self.truth_every}")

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
        depth = self.metric(video)
        rng = np.random.default_rng(np.random.SeedSequence(
            [self.opts.seed, int(video.scene), int(tr.get("seed", 0)), len(video.frames)]))
        a = float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))
        c = float(rng.uniform(0.0, 0.5) * a)
        valid = depth > 0
        disp = np.zeros_like(depth)
        noise = 1.0 + self.opts.noise * rng.standard_normal(size=int(valid.sum())).astype(np.float32)
        disp[valid] = (a / depth[valid] + c) * noise
        truth = {"scale": a, "shift": c}
        if self.opts.truth_every > 0:
            truth["depth_frames"] = np.arange(0, len(depth), self.opts.truth_every)
            truth["depth"] = depth[:: self.opts.truth_every]
        return DepthVideo(depth=disp.astype(np.float32), kind="relative_disparity", truth=truth)
