"""video=folder: recorded (or separately generated) demonstration videos read from a directory, one per
initial scene of the capture (naming in ``docs/capture-folder.md``): ``NNN.mp4`` or a folder ``NNN/`` of
PNG frames, its fps in ``NNN.yaml`` (``fps: 16``), optionally the sim's record in ``NNN.truth.pkl``
(``flows.export videos=true`` writes them all).

A generated video starts from the captured image: its frames must have the capture's size and its first
frame must match the scene's image within ``first_frame_tol`` (mean absolute difference, 8-bit levels).
``preflight()`` checks each video's header, length, size and first frame against the capture folder
(``capture``, or the folder above ``path`` when it is one), before any node computes.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plugins.capture import folder as capture_folder
from plugins.capture.folder import read_truth
from plugins.common.folder_files import digest_files, first_line, input_error, read_mapping, read_rgb, scene_name
from registry.artifacts import Capture, Prompts, Video
from registry.contracts import VideoPlugin
from registry.options import ConfigError, check

STAGE = "video=folder"
TRUTH_SUFFIX = ".truth.pkl"
SIDECARS = (".yaml", ".json")


def frame_name(k: int) -> str:
    return f"{k:04d}.png"


# -- one video on disk ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VideoFiles:
    """Where scene ``scene``'s video lies: an mp4 or a folder of frames, an fps sidecar, a truth record."""

    folder: Path
    scene: int

    @property
    def stem(self) -> Path:
        return self.folder / scene_name(self.scene)

    def source(self) -> Path:
        mp4, frames = self.stem.with_suffix(".mp4"), self.stem
        if mp4.is_file() and frames.is_dir():
            raise input_error(STAGE, mp4, f"both {mp4.name} and the frame folder {frames.name}/ exist; keep one")
        if mp4.is_file() or frames.is_dir():
            return mp4 if mp4.is_file() else frames
        raise input_error(STAGE, mp4, f"missing (the video of scene {scene_name(self.scene)}: "
                                      f"{mp4.name} or a folder {frames.name}/ of PNG frames)")

    def sidecar(self) -> Path | None:
        found = [self.stem.with_suffix(s) for s in SIDECARS if self.stem.with_suffix(s).is_file()]
        return found[0] if found else None

    def truth(self) -> Path:
        return self.stem.with_name(self.stem.name + TRUTH_SUFFIX)


def frame_paths(frames: Path) -> list[Path]:
    return sorted(frames.glob("*.png"))


def read_frames(src: Path) -> np.ndarray:
    """T x H x W x 3 uint8 from an mp4 (imageio-ffmpeg) or a folder of PNG frames (sorted by name)."""
    if src.is_dir():
        paths = frame_paths(src)
        if len(paths) < 2:
            raise input_error(STAGE, src, f"{len(paths)} frame(s); a video needs at least 2")
        frames = [read_rgb(p, STAGE) for p in paths]
        for p, f in zip(paths, frames):
            if f.shape != frames[0].shape:
                raise input_error(STAGE, p, f"frame of size {frame_size(f.shape)} but {paths[0].name} is "
                                            f"{frame_size(frames[0].shape)}")
        return np.stack(frames)
    frames = _decode_mp4(src)
    if len(frames) < 2:
        raise input_error(STAGE, src, f"{len(frames)} frame(s); a video needs at least 2")
    return frames


def frame_size(shape: tuple) -> str:
    return f"{shape[1]} x {shape[0]}"


def _decode_mp4(src: Path, limit: int | None = None) -> np.ndarray:
    import imageio.v3 as iio

    try:
        frames = list(itertools.islice(iio.imiter(src, plugin="FFMPEG"), limit))
    except (OSError, RuntimeError, ValueError, IndexError, StopIteration) as e:  # ffmpeg's ways of refusing
        raise input_error(STAGE, src, f"cannot read the video (truncated or not an mp4: {first_line(e)})") from None
    if frames and (frames[0].ndim != 3 or frames[0].shape[2] != 3 or frames[0].dtype != np.uint8):
        raise input_error(STAGE, src, f"expected 8-bit RGB frames, got {frames[0].dtype} of shape {frames[0].shape}")
    return np.stack(frames) if frames else np.empty((0, 0, 0, 3), np.uint8)


def head(src: Path) -> tuple[np.ndarray, int, tuple[int, int]]:
    """Cheaply: (the first frame, min(frames, 2), (H, W) of every frame) without decoding the whole video."""
    from PIL import Image

    if src.is_dir():
        paths = frame_paths(src)
        if not paths:
            raise input_error(STAGE, src, "0 frame(s); a video needs at least 2")
        first = read_rgb(paths[0], STAGE)
        for p in paths[1:]:  # headers only
            try:
                with Image.open(p) as im:
                    size = im.size[::-1]
            except (OSError, ValueError, SyntaxError) as e:
                raise input_error(STAGE, p, "cannot read the image (truncated or not a PNG: "
                                            f"{first_line(e)})") from None
            if size != first.shape[:2]:
                raise input_error(STAGE, p, f"frame of size {frame_size(size)} but {paths[0].name} is "
                                            f"{frame_size(first.shape)}")
        return first, min(len(paths), 2), first.shape[:2]
    frames = _decode_mp4(src, limit=2)
    if not len(frames):
        raise input_error(STAGE, src, "0 frame(s); a video needs at least 2")
    return frames[0], len(frames), frames.shape[1:3]


def read_fps(files: VideoFiles, src: Path, default: float | None) -> float:
    """The sidecar's ``fps``, else the option, else (an mp4) the container's."""
    side = files.sidecar()
    if side is not None:
        fps = read_mapping(side, STAGE).get("fps")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not np.isfinite(fps) or fps <= 0:
            raise input_error(STAGE, side, f"'fps' must be a number > 0, got {fps!r}")
        return float(fps)
    if default is not None:
        return float(default)
    if src.suffix == ".mp4":
        import imageio.v3 as iio

        try:
            fps = float(iio.immeta(src, plugin="FFMPEG").get("fps") or 0)
        except (OSError, RuntimeError, ValueError) as e:
            raise input_error(STAGE, src, f"cannot read the video's fps: {first_line(e)}") from None
        if fps > 0:
            return fps
    raise input_error(STAGE, files.stem.with_suffix(".yaml"), "missing: no fps for this video (write "
                                                              "'fps: 16' here, or set video.fps)")


# -- the checks against the capture ------------------------------------------------------------------------
def check_frames(src: Path, scene: int, n: int, size: tuple[int, int], want: tuple[int, int], first: np.ndarray,
                 image: np.ndarray, tol: float) -> None:
    """At least 2 frames of the capture's size (H, W), the first one the scene's captured image."""
    if n < 2:
        raise input_error(STAGE, src, f"{n} frame(s); a video needs at least 2")
    if tuple(size) != tuple(want):
        raise input_error(STAGE, src, f"frames are {frame_size(size)} but the capture's images are "
                                      f"{frame_size(want)} (width x height)")
    diff = float(np.abs(first.astype(np.int16) - image.astype(np.int16)).mean())
    if diff > tol:
        raise input_error(STAGE, src, f"the first frame differs from the captured image of scene {scene_name(scene)} "
                                      f"by {diff:.1f} levels on average (tolerance {tol:g}): a generated video "
                                      "starts from its scene's image")


class FolderVideo(VideoPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        path: str = ""  # the folder of videos 000.mp4 or 000/ (docs/capture-folder.md); must be set
        capture: str = ""  # capture folder checked against before any work; "": the folder above path, if one
        fps: float | None = None  # for videos without an NNN.yaml sidecar (an mp4 also carries its own)
        first_frame_tol: float = 8.0  # mean absolute difference (0-255 levels) of frame 0 to the captured image
        truth: bool = True  # read NNN.truth.pkl (the sim's record, from flows.export) when present

        def __post_init__(self):
            check(self.fps is None or self.fps > 0, "fps", f"must be > 0 or null, got {self.fps}")
            check(self.first_frame_tol >= 0, "first_frame_tol", f"must be >= 0, got {self.first_frame_tol}")

    def folder(self) -> Path:
        if not self.opts.path:
            raise ConfigError("video.path: not set; name the folder of videos (video.path=DIR, "
                              "naming in docs/capture-folder.md)")
        folder = Path(self.opts.path).expanduser()
        if not folder.is_dir():
            raise input_error(STAGE, folder, "no such folder of videos")
        return folder

    def capture_folder(self) -> Path | None:
        """Where the capture's files are for the checks before any work (None: checked in ``generate``)."""
        if self.opts.capture:
            return Path(self.opts.capture).expanduser()
        parent = self.folder().parent
        return parent if any((parent / n).is_file() for n in capture_folder.CAMERA) else None

    def fingerprint(self) -> str:
        return digest_files(self.folder())

    def preflight(self) -> None:
        folder, cap = self.folder(), self.capture_folder()
        if cap is None:  # no capture to check against: at least every video present must be readable
            scenes = sorted({int(p.stem) for p in folder.iterdir() if p.stem.isdigit() and len(p.stem) == 3})
            if not scenes:
                raise input_error(STAGE, folder, "no videos (000.mp4 or 000/ of PNG frames, ...)")
            for scene in scenes:
                self._check_header(folder, scene, None, None)
            return
        camera, _ = capture_folder.read_camera(cap, STAGE)
        for scene in range(capture_folder.count_scenes(cap, STAGE)):
            image = read_rgb(cap / capture_folder.RGB_DIR / f"{scene_name(scene)}.png", STAGE)
            self._check_header(folder, scene, (camera.height, camera.width), image)

    def _check_header(self, folder: Path, scene: int, want: tuple[int, int] | None, image: np.ndarray | None) -> None:
        files = VideoFiles(folder, scene)
        src = files.source()
        first, n, size = head(src)
        read_fps(files, src, self.opts.fps)
        if want is None:
            if n < 2:
                raise input_error(STAGE, src, f"{n} frame(s); a video needs at least 2")
            return
        check_frames(src, scene, n, size, want, first, image, self.opts.first_frame_tol)

    def generate(self, capture: Capture, scene: int, prompts: Prompts, task: dict, seed: int) -> Video:
        """The recorded video of ``scene`` (``prompts`` and ``seed`` made it already: unused here)."""
        files = VideoFiles(self.folder(), int(scene))
        src = files.source()
        frames = read_frames(src)
        want = (capture.camera.height, capture.camera.width)
        check_frames(src, scene, len(frames), frames.shape[1:3], want, frames[0], capture.scenes[scene].rgb,
                     self.opts.first_frame_tol)
        truth = read_truth(files.truth(), STAGE) if self.opts.truth else None
        return Video(frames=frames, fps=read_fps(files, src, self.opts.fps), scene=int(scene), truth=truth)
