"""depth=depth_anything: Depth Anything (V2) through transformers, frame by frame, made steady over time.

The seed runs Video Depth Anything, whose relative mode is built on the Depth Anything V2 backbone
(Section 3.2); transformers has the per-frame V2 models, not the video one, so this adapter runs V2 on
each frame and adds the temporal consistency the video model has by construction:

* a per-frame model's output is relative disparity up to its own scale and shift on every frame, so a
  static scene's disparity pumps from frame to frame: each frame is fitted affinely (robust least
  squares) onto the previous output on the pixels whose colour did not change, which removes it;
* per-pixel flicker remains: on those unchanged pixels the output is an exponential moving average of
  the aligned frames. Pixels whose colour changed (the moving objects) take the new frame as it is, so
  the depth of what moves neither lags nor smears, which a temporal median over all pixels would do.

What comes out is ``relative_disparity`` (larger = nearer, 0 = invalid) at the video's H x W, as
depth=sim hands it to calibration (eq. 3.1). A checkpoint with a metric head (``depth_estimation_type:
metric`` in its config) gives ``metric`` depth in metres instead, which calibration passes through.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.common.hf import check_device, load_once, pick_device, weights_dir
from registry.artifacts import DepthVideo, Video
from registry.contracts import DepthPlugin
from registry.options import check

WHERE, KEY = "depth=depth_anything", "depth.model"


class DepthAnythingDepth(DepthPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        # the seed's backbone at its Apache-2.0 size (Base and Large are CC-BY-NC-4.0)
        model: str = "depth-anything/Depth-Anything-V2-Small-hf"
        device: str = "auto"  # auto: the first CUDA GPU when there is one, else the CPU
        batch: int = 8  # frames per forward pass
        align: bool = True  # fit every frame's scale and shift onto the previous output
        blend: float = 0.5  # weight of the new frame on unchanged pixels (1: no temporal averaging)
        still: float = 12.0  # largest colour change (0-255, any channel) of an unchanged pixel
        trim: float = 0.2  # share of the worst residuals left out of the alignment fit

        def __post_init__(self):
            check_device(self.device)
            check(self.batch >= 1, "batch", f"must be >= 1, got {self.batch}")
            check(0.0 < self.blend <= 1.0, "blend", f"must be in (0, 1], got {self.blend}")
            check(self.still >= 0, "still", f"must be >= 0, got {self.still}")
            check(0.0 <= self.trim < 1.0, "trim", f"must be in [0, 1), got {self.trim}")

    def preflight(self) -> None:
        weights_dir(self.opts.model, WHERE, KEY, ("depth_anything",))

    def _loaded(self):
        folder = weights_dir(self.opts.model, WHERE, KEY, ("depth_anything",))
        device = pick_device(self.opts.device)

        def load():
            from transformers import AutoImageProcessor, DepthAnythingForDepthEstimation

            model = DepthAnythingForDepthEstimation.from_pretrained(str(folder)).to(device).eval()
            return AutoImageProcessor.from_pretrained(str(folder)), model

        return (*load_once(("depth_anything", str(folder), device), load), device)

    def raw(self, video: Video) -> tuple[np.ndarray, bool]:
        """The model's per-frame output at the video's H x W (T x H x W float32, >= 0) and whether it is
        metric."""
        import torch

        processor, model, device = self._loaded()
        T, H, W = video.frames.shape[:3]
        out = np.empty((T, H, W), dtype=np.float32)
        for s in range(0, T, self.opts.batch):
            chunk = list(video.frames[s: s + self.opts.batch])
            inputs = processor(images=chunk, return_tensors="pt").to(device)
            with torch.inference_mode():
                pred = model(**inputs)
            sized = processor.post_process_depth_estimation(pred, target_sizes=[(H, W)] * len(chunk))
            for k, r in enumerate(sized):
                out[s + k] = r["predicted_depth"].reshape(H, W).float().cpu().numpy()
        # bicubic resizing overshoots below zero beside sharp edges; 0 is "invalid" downstream
        return np.maximum(out, 0.0), model.config.depth_estimation_type == "metric"

    def estimate(self, video: Video) -> DepthVideo:
        raw, metric = self.raw(video)
        o = self.opts
        depth = steady(raw, video.frames, o.blend, o.still, o.trim) if o.align else raw
        return DepthVideo(depth=depth.astype(np.float32), kind="metric" if metric else "relative_disparity")


def changed_pixels(a: np.ndarray, b: np.ndarray, still: float) -> np.ndarray:
    """H x W bool: pixels whose colour differs by more than ``still`` in any channel."""
    return (np.abs(a.astype(np.int16) - b.astype(np.int16)) > still).any(axis=-1)


def affine_fit(x: np.ndarray, y: np.ndarray, trim: float, rounds: int = 3) -> tuple[float, float]:
    """``(a, b)`` with ``a * x + b ~ y``, refitted without the worst ``trim`` share of residuals (what the
    colour test missed: shadows, reflections, the model's halo around a moving edge)."""
    keep = np.ones(len(x), dtype=bool)
    a, b = 1.0, 0.0
    for _ in range(rounds):
        (a, b), *_ = np.linalg.lstsq(np.column_stack([x[keep], np.ones(keep.sum())]), y[keep], rcond=None)
        if trim <= 0:
            break
        res = np.abs(a * x + b - y)
        keep = res <= np.quantile(res, 1.0 - trim)
    return float(a), float(b)


def steady(raw: np.ndarray, frames: np.ndarray, blend: float, still: float, trim: float,
           min_pixels: int = 100) -> np.ndarray:
    """Per-frame outputs ``raw`` (T x H x W, 0 invalid) made consistent over time: each frame aligned
    affinely onto the previous output on unchanged pixels, then averaged into it there (weight ``blend``
    for the new frame); changed pixels take the aligned frame. A frame with too few unchanged valid
    pixels to fit (a cut, a camera jump) starts afresh from its own values."""
    out = np.zeros(raw.shape, dtype=np.float64)
    out[0] = raw[0]
    for k in range(1, len(raw)):
        prev, cur = out[k - 1], raw[k].astype(np.float64)
        same = ~changed_pixels(frames[k], frames[k - 1], still) & (cur > 0) & (prev > 0)
        if same.sum() < min_pixels:
            out[k] = cur
            continue
        step = max(1, int(same.sum()) // 50000)  # enough pixels for two numbers
        a, b = affine_fit(cur[same][::step], prev[same][::step], trim)
        if a <= 0:  # a degenerate fit (no depth contrast): keep the frame's own scale
            a, b = 1.0, 0.0
        aligned = np.where(cur > 0, a * cur + b, 0.0)
        aligned = np.where(aligned > 0, aligned, 0.0)
        out[k] = np.where(same, (1.0 - blend) * prev + blend * aligned, aligned)
    return out.astype(np.float32)
