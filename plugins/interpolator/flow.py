"""interpolator=flow: in-between frames by warping along optical flow (OpenCV's DIS), not by blending.

For neighbours a and b and an in-between time s in (0, 1), the flows from the in-between frame to each
neighbour are approximated from the two bidirectional flows (Jiang et al., Super SloMo, eq. 4):
``F_s->a = -(1 - s) s F_ab + s^2 F_ba`` and ``F_s->b = (1 - s)^2 F_ab - s (1 - s) F_ba``. Each neighbour is
warped to time s (``cv2.remap``) and the two are mixed by time and by how well each pixel's flows agree
forwards and backwards, so an object that moved appears once, where it is at time s.
"""
from __future__ import annotations

from dataclasses import dataclass

from functools import lru_cache

import cv2
import numpy as np

from registry.artifacts import Video
from registry.contracts import InterpolatorPlugin
from registry.options import check

PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
           "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}


@lru_cache(maxsize=4)
def _pixel_grid(h: int, w: int) -> np.ndarray:
    """H x W x 2 pixel coordinates (x, y), float32: made once per image size."""
    return np.dstack(np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32)))


def warp(image: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """``image`` sampled at ``x + flow(x)`` (backward warping)."""
    return cv2.remap(image, _pixel_grid(*flow.shape[:2]) + flow, None, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def consistency(f_ab: np.ndarray, f_ba: np.ndarray, sigma: float) -> np.ndarray:
    """Per pixel of a, how well the flow there comes back (1: a round trip to b and back ends at the start)."""
    round_trip = f_ab + warp(f_ba, f_ab)
    err = cv2.magnitude(round_trip[..., 0], round_trip[..., 1]) / np.float32(sigma)
    return cv2.exp(-(err * err))


class FlowInterpolator(InterpolatorPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        preset: str = "fast"  # DIS preset: ultrafast | fast | medium
        consistency_px: float = 1.5  # forward-backward disagreement (px) at which a warp's weight falls to 1/e

        def __post_init__(self):
            check(self.preset in PRESETS, "preset", f"must be one of {', '.join(PRESETS)}, got '{self.preset}'")
            check(self.consistency_px > 0, "consistency_px", f"must be > 0, got {self.consistency_px}")

    def interpolate(self, video: Video, factor: int) -> Video:
        if factor < 1:
            raise ValueError(f"interpolator: factor must be >= 1, got {factor}")
        frames = video.frames
        if factor == 1 or len(frames) < 2:
            return video
        dis = cv2.DISOpticalFlow_create(PRESETS[self.opts.preset])
        grey = [cv2.cvtColor(f, cv2.COLOR_RGB2GRAY) for f in frames]
        out = np.empty((factor * (len(frames) - 1) + 1,) + frames.shape[1:], dtype=np.uint8)
        for i in range(len(frames) - 1):
            out[i * factor] = frames[i]
            f_ab = dis.calc(grey[i], grey[i + 1], None)
            f_ba = dis.calc(grey[i + 1], grey[i], None)
            for k in range(1, factor):
                out[i * factor + k] = self.between(frames[i], frames[i + 1], f_ab, f_ba, k / factor)
        out[-1] = frames[-1]
        return Video(frames=out, fps=video.fps * factor, scene=video.scene, truth=video.truth)

    def between(self, a: np.ndarray, b: np.ndarray, f_ab: np.ndarray, f_ba: np.ndarray, s: float) -> np.ndarray:
        f_sa = -(1 - s) * s * f_ab + s * s * f_ba
        f_sb = (1 - s) ** 2 * f_ab - s * (1 - s) * f_ba
        wa = np.float32(1 - s) * warp(consistency(f_ab, f_ba, self.opts.consistency_px), f_sa) + np.float32(1e-3)
        wb = np.float32(s) * warp(consistency(f_ba, f_ab, self.opts.consistency_px), f_sb) + np.float32(1e-3)
        return cv2.blendLinear(warp(a, f_sa), warp(b, f_sb), wa, wb)  # (wa a + wb b) / (wa + wb), rounded
