"""The cache keeps depth as float16 (much smaller on disk, float32 again when read, within 0.05%), and
keeps it once: the calibrate node stores its fit, from which the metric depth is computed again."""
import numpy as np

from flows import steps
from flows.store import ArtifactStore
from registry.artifacts import DepthVideo


def _depth(rng) -> np.ndarray:
    """A noisy smooth depth video (what the depth stand-in gives: the noise is what makes it incompressible)."""
    v, u = np.mgrid[0:120, 0:160]
    base = 0.8 + 0.3 * u / 160 + 0.1 * np.sin(v / 15)
    return (base[None] * (1 + 0.003 * rng.standard_normal((20, 120, 160)))).astype(np.float32)


def test_depth_is_stored_small_and_read_back_as_float32_within_the_precision(tmp_path):
    rng = np.random.default_rng(0)
    depth = _depth(rng)
    depth[:, :5] = 0.0  # invalid pixels stay exactly invalid
    store = ArtifactStore(tmp_path)
    store.put("calibrate", "k", DepthVideo(depth, "metric"))
    store.put("plain", "k", {"depth": depth})  # the same array without DepthVideo's storage rule
    back = store.get("calibrate", "k").depth
    assert back.dtype == np.float32 and back.shape == depth.shape
    valid = depth > 0
    assert np.all(back[~valid] == 0)
    assert (np.abs(back - depth)[valid] / depth[valid]).max() < 5e-4
    assert store.path("calibrate", "k").stat().st_size < 0.6 * store.path("plain", "k").stat().st_size


def test_depth_beyond_float16_range_is_kept_in_float32(tmp_path):
    depth = np.full((2, 4, 4), 1e5, np.float32)  # a depth model's raw disparity may be that large
    store = ArtifactStore(tmp_path)
    store.put("depth", "k", DepthVideo(depth, "relative_disparity"))
    assert np.array_equal(store.get("depth", "k").depth, depth)


def test_the_calibrate_entry_is_its_fit_and_gives_back_the_metric_depth_of_the_full_calibration(tmp_path):
    rng = np.random.default_rng(1)
    depth = _depth(rng)
    rel = DepthVideo(np.where(depth > 0, 0.7 / depth + 0.1, 0).astype(np.float32), "relative_disparity")
    rel.depth[3:] *= 1.02  # a per-frame drift for the alignment to undo
    reference = depth[0] * (1 + 0.001 * rng.standard_normal(depth[0].shape)).astype(np.float32)
    store = ArtifactStore(tmp_path)
    store.put("depth", "k", rel)
    store.put("calibrate", "k", steps.fit_calibration(store.get("depth", "k"), reference))  # as a run does
    assert store.path("calibrate", "k").stat().st_size < 0.01 * store.path("depth", "k").stat().st_size
    metric = steps.calibrated(store.get("calibrate", "k"), store.get("depth", "k"), reference)
    whole, _ = steps.calibrate(store.get("depth", "k"), reference)
    assert np.array_equal(metric.depth, whole.depth)
    assert np.abs(metric.depth[1:] - depth[1:]).mean() / depth.mean() < 0.003
