"""``python -m flows.bench_stereo``: mesh=stereo's matcher (``plugins.mesh.stereo.disparity``) on real
pixels, the Middlebury 2014 motorcycle pair that scikit-image ships with its ground-truth disparity
(``skimage.data.stereo_motorcycle``: 741 x 500, already down-sampled 4x from the benchmark, so its
disparities reach ~60 px, not the ~250 px of the full-size pair; no further down-sampling here).

    python -m flows.bench_stereo                          # the options of conf/mesh/stereo.yaml
    python -m flows.bench_stereo --num-disparities 64 --block-size 7

Printed: the bad-pixel rate (|d - d_true| > 2 px) over the pixels where the truth is valid (finite,
> 0) and the matcher returned a disparity, and the share of truth-valid pixels it returned none for.
SGBM returns none in the left band as wide as ``num_disparities`` (no right pixel to search there), so
the unmatched share is also given beyond that band.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

BAD_PX = 2.0  # the Middlebury "bad 2.0" threshold


@dataclass(frozen=True)
class StereoScore:
    bad: float  # share of compared pixels off by more than BAD_PX
    unmatched: float  # share of truth-valid pixels without a disparity
    unmatched_beyond_band: float  # the same, right of the left band SGBM cannot search
    compared: int  # pixels in the bad-pixel rate
    seconds: float


def default_options() -> tuple[int, int]:
    """(num_disparities, block_size) as conf/mesh/stereo.yaml sets them (what a run uses)."""
    import yaml

    from flows.preflight import CONF

    conf = yaml.safe_load((CONF / "mesh" / "stereo.yaml").read_text())
    return int(conf["num_disparities"]), int(conf["block_size"])


def motorcycle() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(left, right, true disparity with NaN where unknown); scikit-image marks unknown with inf."""
    from skimage import data

    left, right, disp = data.stereo_motorcycle()
    disp = np.asarray(disp, dtype=np.float32)
    return left, right, np.where(np.isfinite(disp) & (disp > 0), disp, np.nan)


def score(left: np.ndarray, right: np.ndarray, truth: np.ndarray, num_disparities: int,
          block_size: int) -> StereoScore:
    from plugins.mesh.stereo import disparity

    t0 = time.perf_counter()
    d = disparity(left, right, num_disparities, block_size)
    seconds = time.perf_counter() - t0
    valid = np.isfinite(truth)
    got = d > 0  # the matcher's "none" is <= 0
    both = valid & got
    band = np.zeros_like(valid)
    band[:, :num_disparities] = True
    return StereoScore(
        bad=float(np.mean(np.abs(d[both] - truth[both]) > BAD_PX)) if both.any() else 1.0,
        unmatched=float(1.0 - got[valid].mean()),
        unmatched_beyond_band=float(1.0 - got[valid & ~band].mean()),
        compared=int(both.sum()),
        seconds=seconds,
    )


def main() -> None:
    nd, bs = default_options()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num-disparities", type=int, default=nd)
    ap.add_argument("--block-size", type=int, default=bs)
    args = ap.parse_args()
    left, right, truth = motorcycle()
    s = score(left, right, truth, args.num_disparities, args.block_size)
    print(f"Middlebury motorcycle {left.shape[1]} x {left.shape[0]} (true disparity up to "
          f"{np.nanmax(truth):.0f} px), num_disparities={args.num_disparities}, block_size={args.block_size}")
    print(f"bad pixels (> {BAD_PX:g} px): {100 * s.bad:.2f}% of {s.compared} matched truth-valid pixels")
    print(f"no disparity: {100 * s.unmatched:.2f}% of truth-valid pixels "
          f"({100 * s.unmatched_beyond_band:.2f}% right of the {args.num_disparities}-px left band)")
    print(f"matcher time: {s.seconds:.2f} s")


if __name__ == "__main__":
    main()
