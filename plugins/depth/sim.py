"""depth=sim: the stand-in for a monocular video-depth model. Re-renders metric depth from a sim video's
hidden truth at the video's own frame times, then hands back RELATIVE disparity ``a / depth + c`` with an
unknown scale ``a`` and shift ``c`` per video and multiplicative noise (0 stays 0 where depth is
invalid), which calibration (eq. 3.1) must undo."""
from __future__ import annotations

import numpy as np

from plugins.sim.replay import frame_states, replay_world, require_truth
from registry.artifacts import DepthVideo, Video
from registry.contracts import DepthPlugin


class SimDepth(DepthPlugin):
    version = "1"

    def __init__(self, noise: float = 0.01, seed: int = 0, truth_every: int = 8, **kw):
        super().__init__(noise=noise, seed=seed, truth_every=truth_every, **kw)
        # every truth_every-th frame's metric depth is kept in the hidden record for the AbsRel metric
        self.noise, self.seed, self.truth_every = float(noise), int(seed), int(truth_every)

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
            [self.seed, int(video.scene), int(tr.get("seed", 0)), len(video.frames)]))
        a = float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))
        c = float(rng.uniform(0.0, 0.5) * a)
        valid = depth > 0
        disp = np.zeros_like(depth)
        noise = 1.0 + self.noise * rng.standard_normal(size=int(valid.sum())).astype(np.float32)
        disp[valid] = (a / depth[valid] + c) * noise
        truth = {"scale": a, "shift": c}
        if self.truth_every > 0:
            truth["depth_frames"] = np.arange(0, len(depth), self.truth_every)
            truth["depth"] = depth[:: self.truth_every]
        return DepthVideo(depth=disp.astype(np.float32), kind="relative_disparity", truth=truth)
