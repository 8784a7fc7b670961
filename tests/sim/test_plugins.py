import numpy as np
import pytest

from registry.options import InputError

from plugins.capture.sim import SimCapture
from plugins.depth.sim import SimDepth
from plugins.mesh.sim import SimMesh
from plugins.segmenter.sim import SimSegmenter, truth_masks
from plugins.sim.replay import frame_states, replay_world
from plugins.sim.scenes import sample_scenes
from plugins.tracker.sim import SimTracker
from plugins.video.sim import SimVideo
from registry import contracts, se3
from registry.artifacts import Prompts, Video

PROMPTS = Prompts(base="Place the mug under the coffee machine", extended="", grasp="purple mug",
                  target="blue coffee machine")


@pytest.fixture(scope="module")
def capture(task):
    return SimCapture().capture(task)


@pytest.fixture(scope="module")
def video(capture, task):
    return SimVideo(failure_rate=0.0).generate(capture, 2, PROMPTS, task, seed=7)


def test_plugins_subclass_contracts():
    assert issubclass(SimCapture, contracts.CapturePlugin)
    assert issubclass(SimVideo, contracts.VideoPlugin)
    assert issubclass(SimDepth, contracts.DepthPlugin)
    assert issubclass(SimSegmenter, contracts.SegmenterPlugin)
    assert issubclass(SimMesh, contracts.MeshPlugin)
    assert issubclass(SimTracker, contracts.TrackerPlugin)
    assert SimVideo(n_frames=9).options["n_frames"] == 9


def test_capture(capture, task):
    assert len(capture.scenes) == 15
    for s in capture.scenes:
        assert s.rgb.shape == (480, 640, 3) and s.rgb.dtype == np.uint8
        assert s.depth.shape == (480, 640) and s.depth.dtype == np.float32
    assert capture.stereo.left.shape == capture.stereo.right.shape == (480, 640, 3)
    assert capture.stereo.baseline == 0.12 and capture.stereo_scene == 0
    assert np.array_equal(capture.stereo.left, capture.scenes[0].rgb)
    assert capture.camera.T_world_cam.shape == (4, 4)
    tr = capture.truth
    assert len(tr["T_world_grasp"]) == 15
    assert np.allclose(np.stack(tr["T_world_grasp"]), np.stack(sample_scenes(task, 15)))
    assert not np.array_equal(capture.scenes[0].rgb, capture.scenes[1].rgb)


def test_video_frames_and_strings(video, task, tmp_path):
    assert video.frames.shape == (81, 480, 640, 3) and video.frames.dtype == np.uint8
    assert video.fps == 16 and video.scene == 2
    tr = video.truth
    assert tr["poses"]["grasp"].shape == (81, 4, 4) and tr["poses"]["target"].shape == (81, 4, 4)
    assert tr["failure"] == "" and len(tr["times"]) == 81
    # strings: the same state rendered without them differs along thin lines
    world = replay_world(video)
    _, g, tg, _ = frame_states(video)
    k = 40
    world.set_pose("target", tg[k])
    world.set_pose("grasp", g[k])
    plain = world.render_rgb()
    diff = np.abs(plain.astype(int) - video.frames[k].astype(int)).max(-1) > 20
    assert diff.sum() > 100
    assert diff[:60].any()  # they come in from the top of the frame
    # the object moves
    assert np.abs(video.frames[0].astype(int) - video.frames[-1].astype(int)).max() > 50


def test_video_failures_labelled(capture, task):
    v = SimVideo(n_frames=17, fps=4).generate(capture, 0, PROMPTS, task, seed=1, failure="morph")
    assert v.truth["failure"] == "morph" and "morph" in v.truth["failure_info"]
    rates = [SimVideo(n_frames=9, fps=2, failure_rate=1.0).generate(capture, 0, PROMPTS, task, seed=s).truth["failure"]
             for s in range(3)]
    assert all(rates)


def test_depth_is_affine_in_inverse_depth(video):
    """Without the model errors (bias, jitter, edges) the relative disparity is affine in 1 / depth."""
    dv = SimDepth(noise=0.01, bias=0.0, jitter=0.0, edge_px=0, seed=3, truth_every=1).estimate(video)
    assert dv.kind == "relative_disparity" and dv.depth.shape == video.frames.shape[:3]
    metric = dv.truth["depth"]
    for k in (0, 40, 80):
        m = metric[k] > 0
        assert np.array_equal(m, dv.depth[k] > 0)
        A = np.c_[1.0 / metric[k][m], np.ones(m.sum())]
        (a, c), *_ = np.linalg.lstsq(A, dv.depth[k][m], rcond=None)
        resid = dv.depth[k][m] - A @ [a, c]
        assert np.sqrt(np.mean(resid ** 2)) / np.mean(dv.depth[k][m]) < 0.02
        assert a == pytest.approx(dv.truth["scale"], rel=0.05)
    # metric depth matches a direct render of the frame's state
    world = replay_world(video)
    _, g, tg, _ = frame_states(video)
    world.set_pose("target", tg[40])
    world.set_pose("grasp", g[40])
    assert np.allclose(world.render_depth(), metric[40])


def test_depth_follows_interpolated_fps(video):
    """A 32 fps video: frame i is at i / 32 s; the truth poses are resampled there."""
    from plugins.interpolator.linear import LinearInterpolator

    v32 = LinearInterpolator().interpolate(video, 2)
    assert len(v32.frames) == 161
    _, g, _, _ = frame_states(v32)
    G = video.truth["poses"]["grasp"]
    assert np.allclose(g[::2], G)
    assert np.allclose(g[41, :3, 3], (G[20, :3, 3] + G[21, :3, 3]) / 2)
    d = SimDepth(noise=0.0).metric(Video(frames=v32.frames[:84], fps=32.0, scene=video.scene, truth=video.truth))
    d16 = SimDepth(noise=0.0).metric(Video(frames=video.frames[:43], fps=16.0, scene=video.scene,
                                           truth=video.truth))
    assert np.allclose(d[80], d16[40]) and np.allclose(d[82], d16[41])


def test_threaded_rendering_is_safe(video):
    from concurrent.futures import ThreadPoolExecutor

    ref = SimDepth(noise=0.0).metric(Video(frames=video.frames[:6], fps=16.0, scene=video.scene,
                                           truth=video.truth))

    def job(_):
        return SimDepth(noise=0.0).metric(Video(frames=video.frames[:6], fps=16.0, scene=video.scene,
                                                truth=video.truth))

    with ThreadPoolExecutor(3) as ex:
        outs = list(ex.map(job, range(3)))
    for o in outs:
        assert np.allclose(o, ref)


def test_save_demo_media(video):
    import imageio.v2 as imageio

    imageio.mimwrite("/tmp/puppet_demo.mp4", list(video.frames), fps=video.fps)
    imageio.imwrite("/tmp/puppet_frame.png", video.frames[32])
    import os

    assert os.path.getsize("/tmp/puppet_demo.mp4") > 10000


def test_segmenter_and_tracker(video, task, capture):
    labels = [task["grasp"]["name"], task["target"]["name"]]
    masks = truth_masks(video, labels)
    assert masks.index.shape == video.frames.shape[:3] and masks.labels == labels
    assert masks.of(labels[0]).any(axis=(1, 2)).all() and masks.of(labels[1]).any(axis=(1, 2)).all()
    # purple pixels under the mug mask
    px = video.frames[0][masks.of(labels[0])[0]].astype(int).mean(0)
    assert px[2] > px[1] and px[0] > px[1]
    seg = SimSegmenter().segment(video, labels)
    assert np.array_equal(seg.index, masks.index)
    # a capture image as a one-frame video carrying the capture's truth
    still = SimSegmenter().segment(Video(frames=capture.scenes[3].rgb[None], fps=1.0, scene=3,
                                         truth=capture.truth), labels)
    assert still.index.shape == (1, 480, 640)
    mug = still.of(labels[0])[0]
    assert mug.sum() > 500 and np.array_equal(mug, capture.scenes[3].depth * mug > 0)
    with pytest.raises(InputError, match="segmenter=sim is an oracle"):  # one line, not a traceback
        SimSegmenter().segment(Video(frames=video.frames[:1], fps=16.0, scene=0), labels)

    mesh = SimMesh().reconstruct(capture, masks, labels[0])
    assert mesh.name == labels[0] and mesh.vertices.shape[1] == 3 and mesh.faces.dtype == np.int64
    assert SimMesh().reconstruct(capture, masks, "target").name == labels[1]

    track = SimTracker(noise_t=0.0, noise_r_deg=0.0).track(video, None, masks, {}, capture.camera)
    assert set(track.poses) == set(labels) and track.fps == 16
    T_cw = se3.inv(capture.camera.T_world_cam)
    assert np.allclose(track.poses[labels[0]], T_cw @ video.truth["poses"]["grasp"])
    assert track.valid[labels[1]].all()
    noisy = SimTracker().track(video, None, masks, {}, capture.camera)
    dt = np.linalg.norm(noisy.poses[labels[0]][:, :3, 3] - track.poses[labels[0]][:, :3, 3], axis=1)
    assert 0 < dt.mean() < 0.006


def test_calibration_undoes_a_monocular_models_errors(video, capture):
    """On the default depth errors (smooth bias, per-frame jitter, smeared edges) the robust calibration
    (smooth scale map, trimmed fit, per-frame alignment) halves the seed's plain eq. 3.1's AbsRel."""
    from flows import steps
    from plugins.sim.metrics import depth_quality

    dv = SimDepth().estimate(video)
    ref = capture.scenes[video.scene].depth
    plain = depth_quality(steps.calibrate(dv, ref, grid=0, trim=0.0)[0], {})["depth_absrel"]
    robust = depth_quality(steps.calibrate(dv, ref)[0], {})["depth_absrel"]
    assert robust < 0.6 * plain and robust < 0.015, (plain, robust)
