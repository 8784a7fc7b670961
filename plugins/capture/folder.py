"""capture=folder: a capture read from a directory: RGB-D images of the initial scenes, the camera's
intrinsics and one stereo pair, laid out as ``docs/capture-folder.md`` describes (``flows.export`` writes
the sim's capture that way). It gives the same ``Capture`` as ``capture=sim``; ``truth`` is None unless
the folder holds the sim's record (``truth.pkl``, written by ``flows.export``).

``preflight()`` reads every file once (decoding is the only way to find a truncated PNG or a NaN in a
depth map) and raises an ``InputError`` naming the file and the problem, before any node computes.
"""
from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from plugins.common.folder_files import (digest_files, find_one, first_line, input_error, integer, number,
                                         read_mapping, read_rgb, scene_name)
from registry.artifacts import RGBD, Camera, Capture, StereoPair
from registry.contracts import CapturePlugin
from registry.options import ConfigError, check

STAGE = "capture=folder"
# the layout (docs/capture-folder.md); flows.export and video=folder use the same names
CAMERA = ("camera.yaml", "camera.json")
STEREO = ("stereo.yaml", "stereo.json")
RGB_DIR, DEPTH_DIR = "rgb", "depth"
DEPTH_EXTS = (".npy", ".npz", ".png")
STEREO_LEFT, STEREO_RIGHT = "stereo/left.png", "stereo/right.png"
TRUTH = "truth.pkl"



def read_camera(folder: Path, stage: str = STAGE) -> tuple[Camera, Path]:
    """Pinhole intrinsics (fx fy cx cy, pixels), the image size and optionally ``T_world_cam`` (4 x 4);
    and the file they came from."""
    path = find_one(folder, CAMERA, stage)
    data = read_mapping(path, stage)
    fx, fy = number(data, "fx", path, stage), number(data, "fy", path, stage)
    cx, cy = number(data, "cx", path, stage, positive=False), number(data, "cy", path, stage, positive=False)
    width, height = integer(data, "width", path, stage), integer(data, "height", path, stage)
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return Camera(K=K, width=width, height=height, T_world_cam=read_pose(data, path, stage)), path


def read_pose(data: dict, path: Path, stage: str) -> np.ndarray | None:
    raw = data.get("T_world_cam")
    if raw is None:
        return None
    try:
        T = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError):
        T = np.empty(0)
    ok = T.shape == (4, 4) and np.isfinite(T).all()
    rigid = ok and np.allclose(T[3], [0, 0, 0, 1]) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4)
    if not rigid:
        raise input_error(stage, path, "'T_world_cam' must be a 4 x 4 rigid transform (rows of 4 numbers, "
                                       "last row 0 0 0 1)")
    return T


# -- depth ------------------------------------------------------------------------------------------------

def depth_file(folder: Path, i: int, stage: str = STAGE) -> Path:
    found = [folder / DEPTH_DIR / f"{scene_name(i)}{ext}" for ext in DEPTH_EXTS]
    found = [p for p in found if p.is_file()]
    if not found:
        raise input_error(stage, folder / DEPTH_DIR / f"{scene_name(i)}.npy",
                          f"missing (the depth of scene {scene_name(i)}: one of "
                          f"{', '.join(scene_name(i) + e for e in DEPTH_EXTS)})")
    if len(found) > 1:
        raise input_error(stage, found[0], f"several depth files for scene {scene_name(i)} "
                                           f"({', '.join(p.name for p in found)}); keep one")
    return found[0]


def read_depth(path: Path, png_unit: float, stage: str = STAGE) -> np.ndarray:
    """Depth as H x W float32 metres (0 = invalid): a 16-bit PNG in ``png_unit`` metres per step, or a
    float ``.npy`` / ``.npz`` in metres."""
    if not path.is_file():
        raise input_error(stage, path, "missing")
    depth = _load_depth_png(path, png_unit, stage) if path.suffix == ".png" else _load_depth_array(path, stage)
    if depth.ndim != 2:
        raise input_error(stage, path, f"depth must be one H x W channel, got shape {depth.shape}")
    if not np.isfinite(depth).all():
        raise input_error(stage, path, f"{int((~np.isfinite(depth)).sum())} NaN or infinite depth values "
                                       "(mark invalid pixels with 0)")
    if (depth < 0).any():
        raise input_error(stage, path, f"{int((depth < 0).sum())} negative depth values (metres; 0 = invalid)")
    return depth.astype(np.float32, copy=False)


def _load_depth_png(path: Path, png_unit: float, stage: str) -> np.ndarray:
    import imageio.v3 as iio

    try:
        raw = iio.imread(path, plugin="pillow")
    except (OSError, ValueError, SyntaxError) as e:
        raise input_error(stage, path, "cannot read the depth image (truncated or not a PNG: "
                                       f"{first_line(e)})") from None
    if raw.dtype != np.uint16:  # an 8-bit PNG is a picture of depth, not a measurement
        raise input_error(stage, path, f"a depth PNG must be 16-bit (millimetres), got {raw.dtype}")
    return raw.astype(np.float32) * np.float32(png_unit)


def _load_depth_array(path: Path, stage: str) -> np.ndarray:
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                arrays = {k: data[k] for k in data.keys()}
        else:
            arrays = {"depth": data}
    except (OSError, ValueError, EOFError) as e:
        raise input_error(stage, path, "cannot read the depth array (truncated or not NumPy: "
                                       f"{first_line(e)})") from None
    if "depth" not in arrays and len(arrays) != 1:
        raise input_error(stage, path, f"an .npz must hold one array, or one named 'depth'; has {sorted(arrays)}")
    depth = arrays.get("depth", next(iter(arrays.values()), None))
    if not np.issubdtype(depth.dtype, np.floating):
        raise input_error(stage, path, f"depth arrays must be float metres, got {depth.dtype}")
    return depth


def check_size(img: np.ndarray, camera: Camera, path: Path, what: str, camera_path: Path, stage: str = STAGE) -> None:
    h, w = img.shape[:2]
    if (w, h) != (camera.width, camera.height):
        raise input_error(stage, path, f"{what} is {w} x {h} but {camera_path.name} says "
                                       f"{camera.width} x {camera.height} (width x height)")


# -- scenes and the stereo pair ----------------------------------------------------------------------------
def count_scenes(folder: Path, stage: str = STAGE) -> int:
    """Scenes are rgb/000.png, 001.png, ... without gaps; at least 2 (the prompter compares them)."""
    rgb = folder / RGB_DIR
    if not rgb.is_dir():
        raise input_error(stage, rgb, "missing (the folder of RGB images 000.png, 001.png, ...)")
    names = sorted(p.name for p in rgb.glob("*.png"))
    odd = [n for n in names if not n[:-4].isdigit() or len(n) != len("000.png")]
    if odd:
        raise input_error(stage, rgb / odd[0], "not a scene name: images are numbered 000.png, 001.png, ...")
    present = {int(n[:-4]) for n in names}
    gap = next((i for i in range(len(names)) if i not in present), None)
    if gap is not None:
        raise input_error(stage, rgb / f"{scene_name(gap)}.png", "missing: scenes are numbered 000.png, 001.png, "
                                                                 f"... without gaps (found {len(names)} images)")
    if len(names) < 2:
        raise input_error(stage, rgb, f"{len(names)} scene(s); at least 2 are needed (the prompter finds the "
                                      "grasped object as what moves between them)")
    return len(names)


def read_stereo(folder: Path, camera: Camera, camera_path: Path, n_scenes: int,
                stage: str = STAGE) -> tuple[StereoPair, int]:
    path = find_one(folder, STEREO, stage)
    data = read_mapping(path, stage)
    baseline = number(data, "baseline", path, stage)
    scene = data.get("scene", 0)
    if isinstance(scene, bool) or not isinstance(scene, int) or not 0 <= scene < n_scenes:
        raise input_error(stage, path, f"'scene' must be the index of the scene the pair shows, "
                                       f"0 to {n_scenes - 1}, got {scene!r}")
    left, right = read_rgb(folder / STEREO_LEFT, stage), read_rgb(folder / STEREO_RIGHT, stage)
    if left.shape != right.shape:
        raise input_error(stage, folder / STEREO_RIGHT, f"{right.shape[1]} x {right.shape[0]} but the left image "
                                                        f"is {left.shape[1]} x {left.shape[0]}")
    check_size(left, camera, folder / STEREO_LEFT, "the stereo image", camera_path, stage)
    return StereoPair(left=left, right=right, baseline=baseline), scene


def read_truth(path: Path, stage: str = STAGE) -> dict | None:
    """The sim's hidden record, as flows.export pickled it (only for the metrics and the sim stand-ins)."""
    if not path.is_file():
        return None
    try:
        with path.open("rb") as f:
            truth = pickle.load(f)  # a pickle runs code: read only folders you made (flows.export)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as e:
        raise input_error(stage, path, f"cannot read the truth record: {first_line(e)}") from None
    if not isinstance(truth, dict):
        raise input_error(stage, path, f"expected a dict, got {type(truth).__name__}")
    return truth


def load_capture(folder: Path, task_name: str, png_unit: float = 0.001, truth: bool = True) -> Capture:
    """Everything in ``folder`` checked and read; ``InputError`` (file and problem) at the first problem."""
    folder = Path(folder).expanduser()
    if not folder.is_dir():
        raise input_error(STAGE, folder, "no such capture folder")
    camera, camera_path = read_camera(folder)
    scenes = []
    for i in range(count_scenes(folder)):
        rgb_path, depth_path = folder / RGB_DIR / f"{scene_name(i)}.png", depth_file(folder, i)
        rgb, depth = read_rgb(rgb_path, STAGE), read_depth(depth_path, png_unit)
        check_size(rgb, camera, rgb_path, "the image", camera_path)
        if depth.shape != rgb.shape[:2]:
            raise input_error(STAGE, depth_path, f"depth is {depth.shape[1]} x {depth.shape[0]} but its image "
                                                 f"{rgb_path.name} is {rgb.shape[1]} x {rgb.shape[0]}")
        scenes.append(RGBD(rgb=rgb, depth=depth))
    stereo, stereo_scene = read_stereo(folder, camera, camera_path, len(scenes))
    record = read_truth(folder / TRUTH) if truth else None
    return Capture(task=task_name, camera=camera, scenes=scenes, stereo=stereo, stereo_scene=stereo_scene,
                   truth=record)


class FolderCapture(CapturePlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        path: str = ""  # the capture folder (docs/capture-folder.md); relative to the working directory
        depth_png_unit: float = 0.001  # metres per step of a 16-bit depth PNG (0.001: millimetres)
        truth: bool = True  # read the sim's record (truth.pkl, from flows.export) when the folder has one

        def __post_init__(self):
            check(self.depth_png_unit > 0, "depth_png_unit", f"must be > 0, got {self.depth_png_unit}")

    def folder(self) -> Path:
        if not self.opts.path:
            raise ConfigError("capture.path: not set; name the capture folder (capture.path=DIR, "
                              "layout in docs/capture-folder.md)")
        return Path(self.opts.path).expanduser()

    def preflight(self) -> None:
        self.capture({"name": ""})

    def fingerprint(self) -> str:
        return digest_files(self.folder(), skip=("videos",))  # the videos are video=folder's

    def capture(self, task: dict[str, Any]) -> Capture:
        o = self.opts
        return load_capture(self.folder(), str(task.get("name", "")), o.depth_png_unit, o.truth)
