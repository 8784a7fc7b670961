"""``python -m flows.export`` writes the sim's capture (and videos) in the folder layout, and
``capture=folder`` / ``video=folder`` read back exactly what the sim made, field by field."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import dataclasses  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import conf  # noqa: E402
from plugins.capture.folder import FolderCapture  # noqa: E402
from plugins.capture.sim import SimCapture  # noqa: E402
from plugins.video.folder import FolderVideo  # noqa: E402
from plugins.video.sim import SimVideo  # noqa: E402
from registry.artifacts import Capture  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
N_SCENES, N_FRAMES = 3, 5


def assert_same(a, b, where="capture"):
    """Equal, recursively through dataclasses, mappings and sequences; arrays equal with their dtype."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
        assert np.array_equal(a, b), f"{where}: arrays differ"
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: keys {sorted(a)} vs {sorted(b)}"
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), f"{where}: {a!r} vs {b!r}"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} vs {b!r}"


@pytest.fixture(scope="module")
def task():
    from flows.train import EVAL_ONLY_TASK_KEYS
    from plugins.sim.task import load_task

    task = load_task(conf.load("task", "hang"))
    return {k: v for k, v in task.items() if k not in EVAL_ONLY_TASK_KEYS}


@pytest.fixture(scope="module")
def sim(task):
    """What flows.train's capture and video nodes make, from the default YAML options."""
    cap = SimCapture(**{**conf.options("capture", "sim"), "n_scenes": N_SCENES}).capture(task)
    video = SimVideo(**{**conf.options("video", "sim"), "n_frames": N_FRAMES})
    return cap, [video.generate(cap, i, None, task, seed=i) for i in range(N_SCENES)]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "hang"
    run = subprocess.run([sys.executable, "-m", "flows.export", "task=hang", f"out={out}", f"scenes={N_SCENES}",
                          "videos=true", f"video.n_frames={N_FRAMES}"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    return out


def test_capture_round_trip_is_exact(exported, sim, task):
    cap, _ = sim
    back = FolderCapture(path=str(exported)).capture(task)
    assert {f.name for f in dataclasses.fields(back)} == {f.name for f in dataclasses.fields(Capture)}
    assert len(back.scenes) == N_SCENES
    assert back.scenes[0].rgb.dtype == np.uint8 and back.scenes[0].depth.dtype == np.float32
    for name in ("task", "camera", "scenes", "stereo", "stereo_scene", "truth"):
        assert_same(getattr(back, name), getattr(cap, name), f"capture.{name}")


def test_truth_is_optional(exported, task, tmp_path):
    assert FolderCapture(path=str(exported), truth=False).capture(task).truth is None
    import shutil

    bare = tmp_path / "bare"
    shutil.copytree(exported, bare, ignore=shutil.ignore_patterns("*.pkl"))
    assert FolderCapture(path=str(bare)).capture(task).truth is None
    FolderCapture(path=str(bare)).preflight()
    FolderVideo(path=str(bare / "videos")).preflight()


def test_video_round_trip_is_exact(exported, sim, task):
    cap, videos = sim
    plugin = FolderVideo(path=str(exported / "videos"))
    plugin.preflight()  # against the capture folder above videos/
    back = FolderCapture(path=str(exported)).capture(task)
    for i, want in enumerate(videos):
        assert_same(plugin.generate(back, i, None, task, seed=i), want, f"video[{i}]")


def test_layout_is_documented():
    from plugins.capture import folder as layout

    doc = (ROOT / "docs" / "capture-folder.md").read_text()
    names = (*layout.CAMERA, *layout.STEREO, layout.STEREO_LEFT, layout.STEREO_RIGHT, layout.TRUTH,
             "rgb/NNN.png", "depth/NNN.npy", "depth/NNN.npz", "depth/NNN.png", "videos/NNN.mp4", "videos/NNN/",
             "NNN.yaml", "NNN.truth.pkl")
    assert not [n for n in names if n not in doc]


def test_mp4_videos_read_within_tolerance(tmp_path, task):
    from flows.export import export

    out = export(["task=hang", f"out={tmp_path / 'mp4'}", "scenes=2", "videos=true", "video_format=mp4",
                  "video.n_frames=4", "capture.width=320", "capture.height=240"])
    plugin = FolderVideo(path=str(out / "videos"))
    plugin.preflight()
    cap = FolderCapture(path=str(out)).capture(task)
    video = plugin.generate(cap, 1, None, task, seed=1)
    assert video.frames.shape == (4, 240, 320, 3) and video.fps == 16.0 and video.truth["scene"] == 1
    assert np.abs(video.frames[0].astype(int) - cap.scenes[1].rgb).mean() < plugin.opts.first_frame_tol


def test_export_refuses_a_used_folder(exported):
    from flows.export import ExportError, export

    with pytest.raises(ExportError, match="exists and is not an empty folder"):
        export(["task=hang", f"out={exported}"])
