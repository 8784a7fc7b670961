"""The seed's basic-colour palette (Figure 3.3) and a per-pixel colour namer shared by the prompter and
the colour segmenter, so that the names one writes are the names the other finds."""
from __future__ import annotations

import cv2
import numpy as np

PALETTE = ["red", "orange", "yellow", "green", "blue", "purple", "pink", "white", "gray", "brown", "black"]

# hue centres on OpenCV's 0-180 scale for the chromatic names
_HUES = {"red": 0, "orange": 14, "yellow": 28, "green": 60, "blue": 110, "purple": 140, "pink": 165}
_CHROMATIC = list(_HUES)


def _nearest_hue_names() -> np.ndarray:
    """Palette index of the nearest chromatic name for each of OpenCV's 180 hues (circular distance;
    ties to the first name), looked up per pixel instead of measured per pixel and name."""
    hue = np.arange(180)[:, None]
    d = np.abs(hue - np.array([_HUES[c] for c in _CHROMATIC]))
    d = np.minimum(d, 180 - d)
    return np.array([PALETTE.index(c) for c in _CHROMATIC], dtype=np.int8)[np.argmin(d, axis=-1)]


_HUE_NAMES = _nearest_hue_names()


def name_pixels(rgb: np.ndarray, min_sat: int = 70, dark: int = 45) -> np.ndarray:
    """Palette index of every pixel (H x W int8, index into ``PALETTE``).

    Dark pixels are black, unsaturated ones white or gray by value; the rest take the nearest hue,
    with dim oranges and reds named brown.
    """
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    out = _HUE_NAMES[h]
    brown = ((out == PALETTE.index("orange")) | (out == PALETTE.index("red"))) & (v < 110)
    out[brown] = PALETTE.index("brown")
    grey = s < min_sat
    out[grey] = np.where(v[grey] > 170, PALETTE.index("white"), PALETTE.index("gray"))
    out[v < dark] = PALETTE.index("black")
    return out


def split_name(name: str) -> tuple[str, str]:
    """'<basic_color> <object_type>' -> (colour, type); raises ValueError naming the bad part."""
    parts = name.strip().lower().split(maxsplit=1)
    if len(parts) != 2 or parts[0] not in PALETTE:
        raise ValueError(f"object name '{name}' is not '<basic_color> <object_type>' "
                         f"with a colour from {', '.join(PALETTE)}")
    return parts[0], parts[1]


def colour_blobs(rgb: np.ndarray, min_area: int = 150) -> list[tuple[str, int, np.ndarray]]:
    """Connected regions of one palette colour (not black, the background): (colour, area, centroid xy)."""
    names = name_pixels(rgb)
    blobs = []
    for idx, colour in enumerate(PALETTE):
        if colour == "black":
            continue
        mask = (names == idx).astype(np.uint8)
        if mask.sum() < min_area:
            continue
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, _, stats, cents = cv2.connectedComponentsWithStats(mask)
        for i in range(1, n):
            if stats[i, cv2.CC_STAT_AREA] >= min_area:
                blobs.append((colour, int(stats[i, cv2.CC_STAT_AREA]), cents[i]))
    return blobs
