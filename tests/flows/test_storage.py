"""The cache keeps depth packed (log-quantised: within 0.1%, float32 again when read, and much smaller
on disk than float16), and keeps it once: the calibrate node stores its fit, from which the metric depth
is computed again."""
import numpy as np

from flows import steps
from flows.store import ArtifactStore
from registry.artifacts import DepthVideo
from registry.codecs import DEPTH_STEP


def _depth(rng) -> np.ndarray:
    """A noisy smooth depth video (what the depth stand-in gives: the noise is what makes it incompressible)."""
    v, u = np.mgrid[0:120, 0:160]
    base = 0.8 + 0.3 * u / 160 + 0.1 * np.sin(v / 15)
    return (base[None] * (1 + 0.003 * rng.standard_normal((20, 120, 160)))).astype(np.float32)


def test_depth_is_stored_small_and_read_back_as_float32_within_the_step(tmp_path):
    rng = np.random.default_rng(0)
    depth = _depth(rng)
    depth[:, :5] = 0.0  # invalid pixels stay exactly invalid
    depth[:, 60:70, 40:50] = 0.0
    truth = {"depth": depth[::4] * 1.5}
    store = ArtifactStore(tmp_path)
    store.put("calibrate", "k", DepthVideo(depth, "metric", truth=truth))
    store.put("half", "k", {"depth": depth.astype(np.float16)})  # the same array as float16
    back = store.get("calibrate", "k")
    assert back.depth.dtype == np.float32 and back.depth.shape == depth.shape
    valid = depth > 0
    assert np.all(back.depth[~valid] == 0)
    rel = np.abs(back.depth - depth)[valid] / depth[valid]
    assert rel.max() <= np.expm1(DEPTH_STEP / 2) + 1e-6 and rel.max() > 1e-4  # quantised, within half a step
    assert np.sqrt(np.mean(rel ** 2)) < 0.3 * 0.003  # well under the depth's own noise
    t = back.truth["depth"]
    assert np.all(t[truth["depth"] == 0] == 0)
    assert np.abs(t - truth["depth"]).max() < 1e-4 * truth["depth"].max()  # the truth at a finer step
    assert store.path("calibrate", "k").stat().st_size < 0.7 * store.path("half", "k").stat().st_size


def test_depth_the_code_does_not_cover_is_kept_as_it_is(tmp_path):
    store = ArtifactStore(tmp_path)
    large = np.full((2, 4, 4), 1e5, np.float32)  # a depth model's raw disparity may be that large: packed
    store.put("depth", "a", DepthVideo(large, "relative_disparity"))
    np.testing.assert_allclose(store.get("depth", "a").depth, large, rtol=1e-3)
    wide = large.copy()
    wide[0, 0, 0] = 1e-25  # more than 2^15 steps from the largest value
    not_finite = large.copy()
    not_finite[1, 1, 1] = np.nan
    for key, d in (("b", wide), ("c", not_finite)):
        store.put("depth", key, DepthVideo(d, "relative_disparity"))
        np.testing.assert_array_equal(store.get("depth", key).depth, d)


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


def test_the_rollout_video_is_stored_as_h264_a_fraction_of_its_frames(tmp_path):
    from registry.artifacts import EvalResult

    frames = np.full((50, 240, 320, 3), 90, np.uint8)
    v, u = np.mgrid[0:240, 0:320]
    frames[..., 1] = (u // 2).astype(np.uint8)  # a gradient, and a square moving across it
    for k in range(50):
        frames[k, 100:140, 4 * k:4 * k + 40] = (220, 60, 40)
    store = ArtifactStore(tmp_path)
    store.put("evaluate", "k", EvalResult("gantry", [], frames))
    store.put("raw", "k", {"video": frames})
    back = store.get("evaluate", "k").video
    assert back.shape == frames.shape and back.dtype == np.uint8
    assert np.abs(back.astype(int) - frames).mean() < 3  # lossy, but the same pictures
    assert np.abs(back[30, 110:130, 130:150].astype(int) - (220, 60, 40)).max() < 30  # the square where it was
    assert store.path("evaluate", "k").stat().st_size < 0.2 * store.path("raw", "k").stat().st_size
