"""``python -m flows.export task=hang out=DIR [scenes=N] [videos=true] [video_format=png|mp4]``: write the
``capture=sim`` capture of a task (as ``flows.train`` builds it) in the folder layout that ``capture=folder``
reads (``docs/capture-folder.md``); with ``videos=true`` also the ``video=sim`` video of every scene, in
the layout ``video=folder`` reads, so either can stand in for the sim on a round trip.

Any other ``key=value`` is a ``flows.train`` override (``capture.width=320``, ``video.n_frames=9``). The
sim's hidden records go to ``truth.pkl`` files beside the data, so the metrics still work on the way back.
Depth is written as float32 ``.npy`` (exact), images and frames as PNG (exact); ``video_format=mp4`` is
smaller and lossy.
"""
from __future__ import annotations

import pickle
import sys
from pathlib import Path

import numpy as np
import yaml

from plugins.capture import folder as layout
from registry.artifacts import Capture, Video
from registry.options import InputError

OWN_KEYS = ("out", "scenes", "videos", "video_format")
VIDEO_FORMATS = ("png", "mp4")


class ExportError(InputError):
    """A bad command line or output folder: one line, exit code 2."""


# -- writing the layout --------------------------------------------------------------------------------------
def write_mapping(path: Path, data: dict) -> None:
    path.write_text(yaml.safe_dump(data, sort_keys=False, default_flow_style=None))  # matrix rows on one line


def write_png(path: Path, img: np.ndarray) -> None:
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, img, plugin="pillow", extension=".png")


def write_pickle(path: Path, obj) -> None:
    with path.open("wb") as f:
        pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)


def camera_mapping(capture: Capture) -> dict:
    cam = capture.camera
    K = np.asarray(cam.K, dtype=float)
    data = {"fx": float(K[0, 0]), "fy": float(K[1, 1]), "cx": float(K[0, 2]), "cy": float(K[1, 2]),
            "width": int(cam.width), "height": int(cam.height)}
    if cam.T_world_cam is not None:  # plain floats: YAML writes their repr, which reads back exactly
        data["T_world_cam"] = [[float(x) for x in row] for row in np.asarray(cam.T_world_cam)]
    return data


def write_capture(capture: Capture, out: Path) -> None:
    write_mapping(out / layout.CAMERA[0], camera_mapping(capture))
    write_mapping(out / layout.STEREO[0], {"baseline": float(capture.stereo.baseline),
                                           "scene": int(capture.stereo_scene)})
    (out / layout.DEPTH_DIR).mkdir(parents=True, exist_ok=True)
    for i, s in enumerate(capture.scenes):
        write_png(out / layout.RGB_DIR / f"{layout.scene_name(i)}.png", s.rgb)
        np.save(out / layout.DEPTH_DIR / f"{layout.scene_name(i)}.npy", np.asarray(s.depth, dtype=np.float32))
    write_png(out / layout.STEREO_LEFT, capture.stereo.left)
    write_png(out / layout.STEREO_RIGHT, capture.stereo.right)
    if capture.truth is not None:
        write_pickle(out / layout.TRUTH, capture.truth)


def write_video(video: Video, videos: Path, fmt: str) -> None:
    """``videos/NNN/0000.png ...`` (or ``videos/NNN.mp4``), its fps in ``NNN.yaml``, its truth in
    ``NNN.truth.pkl``."""
    from plugins.video import folder as vlayout

    name = layout.scene_name(video.scene)
    videos.mkdir(parents=True, exist_ok=True)
    if fmt == "mp4":
        import imageio.v3 as iio

        # macro_block_size=1: keep the capture's size (imageio would pad it to a multiple of 16)
        iio.imwrite(videos / f"{name}.mp4", video.frames, fps=float(video.fps), extension=".mp4", macro_block_size=1)
    else:
        for k, frame in enumerate(video.frames):
            write_png(videos / name / vlayout.frame_name(k), frame)
    write_mapping(videos / f"{name}.yaml", {"fps": float(video.fps)})
    if video.truth is not None:
        write_pickle(videos / f"{name}{vlayout.TRUTH_SUFFIX}", video.truth)


# -- building what flows.train would -------------------------------------------------------------------------
def parse_args(argv: list[str]) -> tuple[dict, list[str]]:
    """(our own options, the rest as flows.train overrides)."""
    own = {"scenes": None, "videos": False, "video_format": "png", "out": None}
    rest = []
    for arg in argv:
        key, eq, value = arg.partition("=")
        if key not in OWN_KEYS:
            rest.append(arg)
            continue
        if not eq or not value:
            raise ExportError(f"export: {key}: expected {key}=VALUE")
        own[key] = value
    if not own["out"]:
        raise ExportError("export: out: not set; name the folder to write (out=DIR)")
    if own["scenes"] is not None:
        if not str(own["scenes"]).isdigit():
            raise ExportError(f"export: scenes: expected a whole number, got {own['scenes']!r}")
        rest.append(f"capture.n_scenes={int(own['scenes'])}")
    if isinstance(own["videos"], str):
        if own["videos"].lower() not in ("true", "false"):
            raise ExportError(f"export: videos: expected true or false, got {own['videos']!r}")
        own["videos"] = own["videos"].lower() == "true"
    if own["video_format"] not in VIDEO_FORMATS:
        raise ExportError(f"export: video_format: expected one of {', '.join(VIDEO_FORMATS)}, "
                          f"got {own['video_format']!r}")
    return own, rest


def compose(overrides: list[str]):
    """The train config with these overrides (Hydra's compose: the same defaults as flows.train)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from flows.preflight import CONF, UsageError, check_overrides

    try:
        check_overrides(overrides)
    except UsageError as e:
        raise ExportError(f"export: {e}") from None
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return hydra_compose(config_name="train", overrides=overrides)


def scene_task(cfg) -> dict:
    """The task as flows.train hands it to the capture and the video nodes (validated, eval-only keys out)."""
    from flows.preflight import CONF
    from flows.train import EVAL_ONLY_TASK_KEYS
    from plugins.sim.task import load_task
    from registry.options import plain

    task = load_task(plain(cfg.task), source=str(CONF / "task" / f"{cfg.task.name}.yaml"))
    return {k: v for k, v in task.items() if k not in EVAL_ONLY_TASK_KEYS}


def sim_plugin(cfg, kind: str):
    import registry
    from registry.options import plain

    if str(cfg[kind].name) != "sim":
        raise ExportError(f"export: {kind}: exports {kind}=sim only, got {kind}={cfg[kind].name}")
    return registry.load(kind, "sim", **{k: v for k, v in plain(cfg[kind]).items() if k != "name"})


def prepare_out(out: Path) -> None:
    """A new or empty folder: files left from a bigger export would read back as extra scenes."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ExportError(f"export: {out}: exists and is not an empty folder; choose a new out=DIR")
    out.mkdir(parents=True, exist_ok=True)


def export(argv: list[str]) -> Path:
    own, overrides = parse_args(argv)
    cfg = compose(overrides)
    out = Path(own["out"]).expanduser()
    task = scene_task(cfg)
    capture_plugin = sim_plugin(cfg, "capture")
    video_plugin = sim_plugin(cfg, "video") if own["videos"] else None
    prepare_out(out)
    capture = capture_plugin.capture(task)
    write_capture(capture, out)
    if video_plugin is not None:
        import registry
        from flows.train import expand_prompt, generate_video
        from registry.options import plain

        prompter = registry.load("prompter", str(cfg.prompter.name),
                                 **{k: v for k, v in plain(cfg.prompter).items() if k != "name"})
        prompts = expand_prompt(prompter, capture, task["prompt"])
        for scene in range(len(capture.scenes)):  # seeds as flows.train draws them
            write_video(generate_video(video_plugin, capture, prompts, task, scene), out / "videos",
                        own["video_format"])
    return out


def main(argv: list[str] | None = None) -> None:
    from flows.checks import RUN_ERRORS

    try:
        out = export(sys.argv[1:] if argv is None else argv)
    except RUN_ERRORS as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
