"""segmenter=color: masks of '<basic_color> <object_type>' prompts from the colours alone.

A stand-in for Grounded SAM that reads only the image and the prompts. All prompts are segmented in one
pass: every pixel has exactly one palette name, so a pixel can go to one prompt at most (the global
suppression the seed needs); per prompt, the largest blob of its colour is kept, with blobs close to it
(an object split by a string or the gripper).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plugins.common.palette import PALETTE, name_pixels, split_name
from registry.artifacts import Masks, Video
from registry.contracts import SegmenterPlugin
from registry.options import check


def _main_blob(mask: np.ndarray, min_area: int, join_px: int) -> tuple[np.ndarray, float]:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
    if n <= 1:
        return np.zeros_like(mask, dtype=bool), 0.0
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = 1 + int(np.argmax(areas))
    if areas[best - 1] < min_area:
        return np.zeros_like(mask, dtype=bool), 0.0
    keep = labels == best
    if join_px > 0:
        near = cv2.dilate(keep.astype(np.uint8), np.ones((2 * join_px + 1,) * 2, np.uint8)) > 0
        for i in range(1, n):
            if i != best and near[labels == i].any():
                keep |= labels == i
    score = float(areas[best - 1] / max(mask.sum(), 1))
    return keep, score


class ColorSegmenter(SegmenterPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        min_area: int = 80  # pixels; smaller blobs are noise
        join_px: int = 4  # blobs this close to the main one belong to the same object (split by a string)
        close_px: int = 2  # morphological closing radius

        def __post_init__(self):
            for k in ("min_area", "join_px", "close_px"):
                check(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")

    def segment(self, video: Video, prompts: list[str]) -> Masks:
        o = self.opts
        frames = video.frames
        colours = [PALETTE.index(split_name(p)[0]) for p in prompts]
        T, H, W = frames.shape[:3]
        index = np.zeros((T, H, W), dtype=np.uint8)
        scores = np.zeros((T, len(prompts)), dtype=np.float32)
        kernel = np.ones((2 * o.close_px + 1,) * 2, np.uint8)
        for t in range(T):
            names = name_pixels(frames[t])
            for i, c in enumerate(colours):
                raw = names == c
                if o.close_px:
                    raw = cv2.morphologyEx(raw.astype(np.uint8), cv2.MORPH_CLOSE, kernel) > 0
                mask, scores[t, i] = _main_blob(raw & (index[t] == 0), o.min_area, o.join_px)
                index[t][mask] = i + 1
        return Masks(labels=list(prompts), index=index, scores=scores)
