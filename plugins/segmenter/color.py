"""segmenter=color: masks of '<basic_color> <object_type>' prompts from the colours alone.

A stand-in for Grounded SAM that reads only the image and the prompts. All prompts are segmented in one
pass: every pixel has exactly one palette name, so a pixel can go to one prompt at most (the global
suppression the seed needs). Per prompt:

* which blob: on the first frame the largest of its colour; later, the one overlapping the previous
  frame's mask most (temporal consistency: a same-coloured distractor elsewhere is not taken), the
  largest again if none does; blobs close to it join it (an object split by a string or the gripper);
* no sudden growth: a mask that grows past ``max_growth`` times its size in one frame has merged with a
  same-coloured thing that came into contact (a skin-coloured hand beside an orange cup); it keeps to
  the pixels of its colour within ``motion_px`` of the previous frame's mask until the two part again.
  Its size is the larger of its recent size and the largest it was steadily seen: an object that comes
  out again from behind another at once (the grasped mug carried past the target) is back to its own
  size, not merged (it was: the target's mask stayed on the sliver seen while it was hidden);
* shaded sides: the mask grows into connected pixels of the same chromaticity (colour with brightness
  divided out), down to a low brightness, so the dark side of an object under a directional light is
  kept although its palette name is "black" or "brown".
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from plugins.common.palette import PALETTE, name_pixels, split_name
from registry.artifacts import Masks, Video
from registry.contracts import SegmenterPlugin
from registry.options import check


def _main_blob(mask: np.ndarray, min_area: int, join_px: int, previous: np.ndarray | None = None
               ) -> tuple[np.ndarray, float]:
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
    if n <= 1:
        return np.zeros_like(mask, dtype=bool), 0.0
    areas = stats[1:, cv2.CC_STAT_AREA]
    best = 1 + int(np.argmax(areas))
    if previous is not None and previous.any():
        overlap = np.bincount(labels[previous].ravel(), minlength=n)[1:]
        if overlap.max() > 0:
            best = 1 + int(np.argmax(overlap))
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


def chromaticity(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H x W x 2 chromaticity r/(r+g+b), g/(r+g+b); H x W brightness r+g+b in [0, 765])."""
    f = rgb.astype(np.float32)
    total = f.sum(-1)
    return f[..., :2] / np.maximum(total, 1.0)[..., None], total


def grow_shaded(mask: np.ndarray, chroma: np.ndarray, bright: np.ndarray, tol: float, floor: float,
                free: np.ndarray) -> np.ndarray:
    """``mask`` with the connected pixels of its chromaticity (within ``tol``) and brightness >= ``floor``."""
    if mask.sum() < 20:
        return mask
    ref = np.median(chroma[mask], axis=0)
    like = (np.linalg.norm(chroma - ref, axis=-1) < tol) & (bright >= floor) & free
    n, labels = cv2.connectedComponents((like | mask).astype(np.uint8))
    touching = np.unique(labels[mask])
    return np.isin(labels, touching[touching > 0]) & (like | mask)


class ColorSegmenter(SegmenterPlugin):
    version = "3"

    @dataclass(frozen=True)
    class Options:
        min_area: int = 80  # pixels; smaller blobs are noise
        join_px: int = 4  # blobs this close to the main one belong to the same object (split by a string)
        close_px: int = 2  # morphological closing radius
        shade_tol: float = 0.04  # chromaticity distance within which a darker pixel is the same surface
        shade_floor: float = 40.0  # brightness (r + g + b) below which a pixel is shadow, not object
        track: bool = True  # later frames keep to the blob that overlaps the previous frame's mask
        max_growth: float = 1.6  # area over the median of the last frames' past which the mask has merged
        growth_window: int = 16  # frames that median is taken over (0: no growth check)
        motion_px: int = 6  # ... while merged, the mask keeps within this of its last mask before

        def __post_init__(self):
            check(self.max_growth > 1.0, "max_growth", f"must be > 1, got {self.max_growth}")
            for k in ("min_area", "join_px", "close_px", "shade_tol", "shade_floor", "growth_window",
                      "motion_px"):
                check(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")

    def segment(self, video: Video, prompts: list[str]) -> Masks:
        o = self.opts
        frames = video.frames
        colours = [PALETTE.index(split_name(p)[0]) for p in prompts]
        chromatic = [split_name(p)[0] not in ("white", "gray", "black") for p in prompts]
        T, H, W = frames.shape[:3]
        index = np.zeros((T, H, W), dtype=np.uint8)
        scores = np.zeros((T, len(prompts)), dtype=np.float32)
        kernel = np.ones((2 * o.close_px + 1,) * 2, np.uint8)
        areas = np.zeros((T, len(prompts)))
        steady = np.zeros(len(prompts))  # the largest each mask's recent median area has been
        merged: dict[int, tuple[np.ndarray, float]] = {}  # prompt -> (where it may be, its size before)
        for t in range(T):
            names = name_pixels(frames[t])
            chroma, bright = chromaticity(frames[t]) if o.shade_tol > 0 else (None, None)
            for i, c in enumerate(colours):
                raw = names == c
                if o.close_px:
                    raw = cv2.morphologyEx(raw.astype(np.uint8), cv2.MORPH_CLOSE, kernel) > 0
                free = index[t] == 0
                prev = index[t - 1] == i + 1 if (o.track and t > 0) else None
                mask, scores[t, i] = _main_blob(raw & free, o.min_area, o.join_px, prev)
                if o.shade_tol > 0 and chromatic[i] and mask.any():  # a grey's shade is the table's grey
                    mask = grow_shaded(mask, chroma, bright, o.shade_tol, o.shade_floor, free)
                if prev is not None and o.growth_window and prev.any():
                    recent = areas[max(t - o.growth_window, 0):t, i]
                    steady[i] = max(steady[i], float(np.median(recent)))
                    mask = self._no_sudden_growth(mask, prev, recent, steady[i], merged, i)
                index[t][mask] = i + 1
                areas[t, i] = mask.sum()
        return Masks(labels=list(prompts), index=index, scores=scores)

    def _no_sudden_growth(self, mask: np.ndarray, prev: np.ndarray, recent: np.ndarray, steady: float,
                          anchor: dict, i: int) -> np.ndarray:
        """Past ``max_growth`` times its size before, in one frame, the mask has merged with something of its colour:
        it keeps to the pixels within ``motion_px`` of its last mask before the merge, until it is back
        under that size (the larger of the last frames' median area and ``steady``, the largest that
        median has been; held while merged)."""
        o = self.opts
        if i not in anchor:
            size = max(float(np.median(recent)), steady) if len(recent) else 0.0
            # sudden: an object growing past any size it had, in one frame (coming closer is gradual)
            if not len(recent) or mask.sum() <= o.max_growth * max(size, prev.sum()):
                return mask
            k = 2 * o.motion_px + 1
            anchor[i] = (cv2.dilate(prev.astype(np.uint8), np.ones((k, k), np.uint8)) > 0, size)
        near, size = anchor[i]
        if mask.sum() <= o.max_growth * size:
            del anchor[i]
            return mask
        return mask & near
