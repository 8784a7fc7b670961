"""Bad files in a capture or videos folder stop the run before any work: ``preflight()`` raises one
``InputError`` line naming the stage, the file and the problem (each case on a broken copy of an export)."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import imageio.v3 as iio  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

from plugins.capture.folder import FolderCapture  # noqa: E402
from plugins.video.folder import FolderVideo  # noqa: E402
from registry.options import InputError  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
W, H = 320, 240  # small and fast; the prompter finds no colours at 160 x 120


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    from flows.export import export

    return export(["task=hang", f"out={tmp_path_factory.mktemp('export') / 'hang'}", "scenes=3", "videos=true",
                   "video.n_frames=3", f"capture.width={W}", f"capture.height={H}"])


@pytest.fixture
def folder(exported, tmp_path):
    """A copy to break."""
    return Path(shutil.copytree(exported, tmp_path / "capture"))


def capture_error(folder: Path) -> str:
    with pytest.raises(InputError) as e:
        FolderCapture(path=str(folder)).preflight()
    return one_line(e.value, "capture=folder")


def video_error(folder: Path, **options) -> str:
    with pytest.raises(InputError) as e:
        FolderVideo(path=str(folder / "videos"), **options).preflight()
    return one_line(e.value, "video=folder")


def one_line(e: Exception, stage: str) -> str:
    msg = str(e)
    assert "\n" not in msg and msg.startswith(f"{stage}: "), msg
    return msg


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_the_export_passes(folder):
    FolderCapture(path=str(folder)).preflight()
    FolderVideo(path=str(folder / "videos")).preflight()


@pytest.mark.parametrize("name", ["rgb/001.png", "depth/002.npy", "stereo/right.png"])
def test_missing_image(folder, name):
    (folder / name).unlink()
    msg = capture_error(folder)
    assert f"{folder / name}: missing" in msg


@pytest.mark.parametrize("name", ["rgb/000.png", "stereo/left.png", "depth/001.npy"])
def test_truncated_image(folder, name):
    truncate(folder / name)
    msg = capture_error(folder)
    assert str(folder / name) in msg and "truncated" in msg


def test_depth_of_another_size_than_its_rgb(folder):
    np.save(folder / "depth/001.npy", np.ones((H // 2, W // 2), np.float32))
    msg = capture_error(folder)
    assert str(folder / "depth/001.npy") in msg
    assert f"depth is {W // 2} x {H // 2} but its image 001.png is {W} x {H}" in msg


@pytest.mark.parametrize("value, problem", [(np.nan, "NaN"), (-0.5, "negative")])
def test_bad_depth_values(folder, value, problem):
    depth = np.load(folder / "depth/002.npy")
    depth[10, 20] = value
    np.save(folder / "depth/002.npy", depth)
    msg = capture_error(folder)
    assert str(folder / "depth/002.npy") in msg and problem in msg


def test_depth_in_millimetres_png_and_npz(folder):
    depth = np.load(folder / "depth/000.npy")
    (folder / "depth/000.npy").unlink()
    iio.imwrite(folder / "depth/000.png", np.round(depth * 1000).astype(np.uint16))
    np.savez(folder / "depth/001.npz", depth=np.load(folder / "depth/001.npy"))
    (folder / "depth/001.npy").unlink()
    cap = FolderCapture(path=str(folder)).capture({"name": "hang"})
    assert np.abs(cap.scenes[0].depth - depth).max() <= 0.0005 + 1e-6 and cap.scenes[0].depth.dtype == np.float32
    iio.imwrite(folder / "depth/000.png", np.zeros((H, W), np.uint8))  # a picture of depth, not millimetres
    assert "must be 16-bit" in capture_error(folder)


def test_missing_intrinsics(folder):
    (folder / "camera.yaml").unlink()
    msg = capture_error(folder)
    assert f"{folder / 'camera.yaml'}: missing" in msg


@pytest.mark.parametrize("text, problem", [
    ("fx: [1, 2\n", "malformed YAML"),
    ("fx: 400\nfy: 400\ncx: 80\nwidth: 160\nheight: 120\n", "'cy' must be a number"),
    ("fx: -400\nfy: 400\ncx: 80\ncy: 60\nwidth: 160\nheight: 120\n", "'fx' must be > 0"),
    ("fx: 400\nfy: 400\ncx: 80\ncy: 60\nwidth: 160.5\nheight: 120\n", "'width' must be a positive integer"),
    ("fx: 400\nfy: 400\ncx: 80\ncy: 60\nwidth: 160\nheight: 120\nT_world_cam: [[1, 0, 0]]\n",
     "'T_world_cam' must be a 4 x 4"),
    ("- 400\n", "expected a mapping"),
])
def test_malformed_intrinsics(folder, text, problem):
    (folder / "camera.yaml").write_text(text)
    msg = capture_error(folder)
    assert str(folder / "camera.yaml") in msg and problem in msg


def test_malformed_json_intrinsics_and_both_files(folder):
    (folder / "camera.json").write_text('{"fx": 400,')
    assert "keep one" in capture_error(folder)
    (folder / "camera.yaml").unlink()
    msg = capture_error(folder)
    assert str(folder / "camera.json") in msg and "malformed JSON" in msg


def test_images_of_another_size_than_the_intrinsics(folder):
    cam = yaml.safe_load((folder / "camera.yaml").read_text())
    (folder / "camera.yaml").write_text(yaml.safe_dump({**cam, "width": 2 * W}))
    msg = capture_error(folder)
    assert str(folder / "rgb/000.png") in msg and f"is {W} x {H} but camera.yaml says {2 * W} x {H}" in msg


def test_fewer_than_two_scenes(folder):
    for name in ("rgb/001.png", "rgb/002.png", "depth/001.npy", "depth/002.npy"):
        (folder / name).unlink()
    msg = capture_error(folder)
    assert str(folder / "rgb") in msg and "1 scene(s); at least 2" in msg


def test_stereo_pair_of_mismatched_sizes(folder):
    right = iio.imread(folder / "stereo/right.png")
    iio.imwrite(folder / "stereo/right.png", right[: H // 2, : W // 2])
    msg = capture_error(folder)
    assert str(folder / "stereo/right.png") in msg
    assert f"{W // 2} x {H // 2} but the left image is {W} x {H}" in msg


def test_stereo_scene_out_of_range(folder):
    (folder / "stereo.yaml").write_text("baseline: 0.12\nscene: 3\n")
    msg = capture_error(folder)
    assert str(folder / "stereo.yaml") in msg and "'scene' must be the index" in msg


def test_video_shorter_than_two_frames(folder):
    for frame in ("0001.png", "0002.png"):
        (folder / "videos/001" / frame).unlink()
    msg = video_error(folder)
    assert str(folder / "videos/001") in msg and "1 frame(s); a video needs at least 2" in msg


def test_mp4_shorter_than_two_frames(folder):
    first = iio.imread(folder / "videos/000/0000.png")
    shutil.rmtree(folder / "videos/000")
    iio.imwrite(folder / "videos/000.mp4", first[None], fps=16, extension=".mp4")
    msg = video_error(folder)
    assert str(folder / "videos/000.mp4") in msg and "1 frame(s)" in msg


def test_video_of_another_size_than_the_capture(folder):
    frames = np.zeros((4, H * 2, W * 2, 3), np.uint8)
    shutil.rmtree(folder / "videos/002")
    iio.imwrite(folder / "videos/002.mp4", frames, fps=16, extension=".mp4")
    msg = video_error(folder)
    assert str(folder / "videos/002.mp4") in msg
    assert f"frames are {W * 2} x {H * 2} but the capture's images are {W} x {H}" in msg


def test_video_frames_of_mixed_sizes(folder):
    iio.imwrite(folder / "videos/001/0002.png", np.zeros((H // 2, W // 2, 3), np.uint8))
    msg = video_error(folder)
    assert str(folder / "videos/001/0002.png") in msg and f"frame of size {W // 2} x {H // 2}" in msg


def test_video_not_starting_from_its_scene(folder):
    first = iio.imread(folder / "videos/001/0000.png")
    iio.imwrite(folder / "videos/001/0000.png", 255 - first)
    msg = video_error(folder)
    assert str(folder / "videos/001") in msg and "first frame differs from the captured image of scene 001" in msg


def test_video_missing_for_a_scene(folder):
    shutil.rmtree(folder / "videos/002")
    msg = video_error(folder)
    assert f"{folder / 'videos/002.mp4'}: missing" in msg


def test_video_without_fps(folder):
    (folder / "videos/000.yaml").unlink()
    msg = video_error(folder)
    assert str(folder / "videos/000.yaml") in msg and "no fps" in msg
    FolderVideo(path=str(folder / "videos"), fps=16.0).preflight()


def test_video_checks_in_generate_without_a_capture_folder(folder, tmp_path):
    """Videos kept apart from the capture: checked against the capture in hand when read."""
    videos = Path(shutil.move(folder / "videos", tmp_path / "videos"))
    plugin = FolderVideo(path=str(videos))
    plugin.preflight()  # readable, long enough; nothing to compare with yet
    cap = FolderCapture(path=str(folder)).capture({"name": "hang"})
    cap.scenes[1].rgb = 255 - cap.scenes[1].rgb
    with pytest.raises(InputError, match=r"^video=folder: .*001: the first frame differs"):
        plugin.generate(cap, 1, None, {}, seed=1)


def test_unset_paths_are_one_line():
    with pytest.raises(InputError, match=r"^capture\.path: not set"):
        FolderCapture().preflight()
    with pytest.raises(InputError, match=r"^video\.path: not set"):
        FolderVideo().preflight()


def test_train_stops_before_any_work_on_a_missing_capture(tmp_path):
    missing = tmp_path / "no-such-capture"
    env = {**os.environ, "MARIONETTE_HOME": str(tmp_path / "state"), "PREFECT_SERVER_ANALYTICS_ENABLED": "false"}
    run = subprocess.run([sys.executable, "-m", "flows.train", "capture=folder", f"capture.path={missing}",
                          f"hydra.run.dir={tmp_path / 'hydra'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr[-3000:]
    assert run.stderr.strip() == f"error: capture=folder: {missing}: no such capture folder"
    assert not (tmp_path / "state" / "artifacts").exists()  # no node ran


def test_a_sweep_goes_on_past_a_job_that_fails_on_bad_input(tmp_path):
    """Hydra multirun: each failing job prints its one line and the next job runs; the sweep ends with
    exit code 2 and the list of failed jobs (flows/sweep.py)."""
    env = {**os.environ, "MARIONETTE_HOME": str(tmp_path / "state"), "PREFECT_SERVER_ANALYTICS_ENABLED": "false"}
    run = subprocess.run([sys.executable, "-m", "flows.train", "-m", "capture=folder",
                          f"capture.path={tmp_path / 'a'},{tmp_path / 'b'}", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr[-3000:]
    for job, name in enumerate("ab"):
        assert f"error: job {job} (capture=folder capture.path={tmp_path / name}): capture=folder: " \
               f"{tmp_path / name}: no such capture folder" in run.stderr, run.stderr
    assert "2 job(s) of the sweep failed" in run.stderr and "Traceback" not in run.stderr


@pytest.mark.parametrize("kind, cls", [("capture", FolderCapture), ("video", FolderVideo)])
def test_plugins_conform_and_their_yaml_holds_the_defaults(kind, cls):
    from registry.testing import check_contract, check_options

    check_contract(kind, cls)
    check_options(cls, ROOT / "conf" / kind / "folder.yaml")


def test_an_edited_folder_is_read_again_a_moved_one_is_not(folder, tmp_path):
    """The folders' contents enter the node's cache key (the options name only the path): an image
    changed in place gives another key, the same folder elsewhere the same key."""
    capture, video = FolderCapture(path=str(folder)), FolderVideo(path=str(folder / "videos"))
    before = capture.fingerprint(), video.fingerprint()
    moved = Path(shutil.copytree(folder, tmp_path / "moved"))
    assert (FolderCapture(path=str(moved)).fingerprint(), FolderVideo(path=str(moved / "videos")).fingerprint()) == before
    rgb = folder / "rgb" / "001.png"
    img = iio.imread(rgb)
    img[0, 0] = 255 - img[0, 0]
    iio.imwrite(rgb, img)
    assert capture.fingerprint() != before[0] and video.fingerprint() == before[1]
    frame = sorted((folder / "videos").rglob("*.png"))[0]
    frame.write_bytes(frame.read_bytes() + b"\0")
    assert video.fingerprint() != before[1]
