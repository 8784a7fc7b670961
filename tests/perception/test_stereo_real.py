"""mesh=stereo's matcher on real pixels: the Middlebury motorcycle pair (scikit-image) against its true
disparity, with the options of conf/mesh/stereo.yaml (flows.bench_stereo prints the same figures)."""
import numpy as np
import pytest

from flows.bench_stereo import default_options, motorcycle, score

# measured: 6.25% bad (> 2 px), 20.4% unmatched (3.9% right of the 128-px left band SGBM cannot search)
MAX_BAD = 0.08
MAX_UNMATCHED = 0.25


@pytest.fixture(scope="module")
def pair():
    return motorcycle()


def test_bad_pixel_rate_is_bounded(pair):
    nd, bs = default_options()
    s = score(*pair, nd, bs)
    assert nd > np.nanmax(pair[2]), "the search range must cover the pair's disparities"
    assert s.compared > 0.5 * np.isfinite(pair[2]).sum()
    assert s.bad < MAX_BAD, f"{100 * s.bad:.2f}% bad pixels"
    assert s.unmatched < MAX_UNMATCHED, f"{100 * s.unmatched:.2f}% unmatched"


@pytest.mark.parametrize("broken", ["swapped images", "huge block"])
def test_bound_catches_a_broken_matcher(pair, broken):
    left, right, truth = pair
    nd, bs = default_options()
    if broken == "swapped images":
        left, right = right, left
    else:
        bs = 51
    assert score(left, right, truth, nd, bs).bad > MAX_BAD
