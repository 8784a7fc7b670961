"""interpolator=linear: intermediate frames by cross-fading neighbours (the simplest stand-in for RIFE)."""
from __future__ import annotations

import numpy as np

from registry.artifacts import Video
from registry.contracts import InterpolatorPlugin
from registry.options import NoOptions


def crossfade(frames: np.ndarray, factor: int) -> np.ndarray:
    """T frames -> factor * (T - 1) + 1 frames; originals kept at every factor-th index."""
    a = frames[:-1].astype(np.float32)
    b = frames[1:].astype(np.float32)
    out = np.empty((factor * (len(frames) - 1) + 1,) + frames.shape[1:], dtype=np.uint8)
    for k in range(factor):
        w = k / factor
        out[k:-1:factor] = np.clip((1 - w) * a + w * b + 0.5, 0, 255).astype(np.uint8)
    out[-1] = frames[-1]
    return out


class LinearInterpolator(InterpolatorPlugin):
    version = "1"
    Options = NoOptions

    def interpolate(self, video: Video, factor: int) -> Video:
        if factor < 1:
            raise ValueError(f"interpolator: factor must be >= 1, got {factor}")
        frames = crossfade(video.frames, factor) if factor > 1 else video.frames
        return Video(frames=frames, fps=video.fps * factor, scene=video.scene, truth=video.truth)
