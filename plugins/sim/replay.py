"""Re-rendering a sim video's hidden truth at any frame times (for depth=sim, segmenter=sim, metrics).

A sim ``Video.truth`` holds: fps, times, poses {"grasp", "target"} (T x 4 x 4 world), T_world_cam,
failure, failure_info, scene, task (the plain task dict), width, height. Frame ``i`` of a (possibly
interpolated) video is at time ``i / video.fps``; the truth poses are resampled there.

A one-frame "video" of an initial scene may instead carry a capture's truth (``Capture.truth``:
T_world_grasp per scene, T_world_target, task); ``video.scene`` then picks the scene, held still.
"""
from __future__ import annotations

import json
import threading
from collections import OrderedDict

import numpy as np

from plugins.sim.puppet import morph_effects
from plugins.sim.task import load_task
from plugins.sim.world import SimWorld
from registry import se3
from registry.artifacts import Video
from registry.options import InputError

_CACHE: "OrderedDict[tuple, SimWorld]" = OrderedDict()
_CACHE_LOCK = threading.Lock()


def cached_world(task: dict, height: int = 480, width: int = 640) -> SimWorld:
    """A world for ``task`` (raw or loaded) reused per thread (a world's state is not shared between
    threads)."""
    task = load_task(task, require_success=False)
    key = (json.dumps(task, sort_keys=True), int(height), int(width), threading.get_ident())
    with _CACHE_LOCK:
        w = _CACHE.get(key)
        if w is not None:
            _CACHE.move_to_end(key)
            return w
    w = SimWorld(task, height=height, width=width)
    with _CACHE_LOCK:
        _CACHE[key] = w
        while len(_CACHE) > 8:
            _CACHE.popitem(last=False)[1].close()
    return w


def require_truth(video: Video, who: str) -> dict:
    t = video.truth
    if not t or "task" not in t or ("poses" not in t and "T_world_grasp" not in t):
        raise InputError(f"{who}: this plugin replays the simulator's hidden truth and needs a video "
                         f"from video=sim (video.truth with 'poses' and 'task'); got truth=None")
    return t


def frame_states(video: Video) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """(times, T_world_grasp, T_world_target, effects) at every frame of ``video``."""
    tr = require_truth(video, "sim replay")
    times = np.arange(len(video.frames)) / float(video.fps)
    if "poses" not in tr:  # a capture's still scene
        n = len(times)
        g = np.repeat(np.asarray(tr["T_world_grasp"][video.scene], dtype=float)[None], n, axis=0)
        tg = np.repeat(np.asarray(tr["T_world_target"], dtype=float)[None], n, axis=0)
        return times, g, tg, [None] * n
    t0 = np.asarray(tr["times"], dtype=float)
    g = se3.resample(np.asarray(tr["poses"]["grasp"]), t0, times)
    tg = se3.resample(np.asarray(tr["poses"]["target"]), t0, times)
    src = np.clip(np.round(times * float(tr["fps"])).astype(int), 0, len(t0) - 1)
    effects = [morph_effects(tr.get("failure_info"), int(k)) for k in src]
    return times, g, tg, effects


def camera_track(truth: dict, effects: list) -> np.ndarray:
    """``T_world_cam`` at every frame (a failed video's camera may move: its effects say how)."""
    T = np.asarray(truth["T_world_cam"], dtype=float)
    return np.stack([T @ e["camera"] if e and e.get("camera") is not None else T for e in effects])


def replay_world(video: Video) -> SimWorld:
    tr = require_truth(video, "sim replay")
    H, W = video.frames.shape[1:3]
    return cached_world(tr["task"], H, W)


def mesh_offset(mesh) -> np.ndarray | None:
    """``T_obj_mesh``: where a mesh's own frame sits on the true object, from the capture's truth the
    pipeline attached to it and the pose ``T_cam_mesh`` at which the stereo scene showed it. None without."""
    tr = getattr(mesh, "truth", None)
    if not tr or "task" not in tr or mesh.T_cam_mesh is None:
        return None
    task = load_task(tr["task"], require_success=False)
    role = next((r for r in ("grasp", "target") if task[r]["name"] == mesh.name), None)
    if role is None:
        return None
    scene = int(tr.get("stereo_scene", 0))
    T_world_obj = np.asarray(tr["T_world_grasp"][scene] if role == "grasp" else tr["T_world_target"], dtype=float)
    T_cam_obj = se3.inv(np.asarray(tr["T_world_cam"], dtype=float)) @ T_world_obj
    return se3.inv(T_cam_obj) @ np.asarray(mesh.T_cam_mesh, dtype=float)
