"""video=sim: the stand-in for the generative video model. From an initial scene, the grasped object is
carried by visible strings along a randomised puppet path (plugins.sim.puppet) to the task's goal pose
relative to the target, with failures injected at ``failure_rate`` and labelled in the hidden truth.

The strings are thin semi-transparent capsules appended to the renderer's scene (never physics), from
far above the top of the frame to attachment points on the object; they come down while the object is
still, during the attach phase.
"""
from __future__ import annotations

import mujoco
import numpy as np

from plugins.sim import objects
from plugins.sim.puppet import FAILURES, inject_failure, morph_effects, puppet_path
from plugins.sim.replay import cached_world, plain
from plugins.sim.world import sample_scenes, target_pose
from registry.artifacts import Capture, Prompts, Video
from registry.contracts import VideoPlugin

STRING_RGBA = np.array([0.9, 0.9, 0.85, 0.55], dtype=np.float32)


def add_capsule(scn, a: np.ndarray, b: np.ndarray, radius: float, rgba: np.ndarray = STRING_RGBA) -> None:
    """Append a decorative capsule from ``a`` to ``b`` to an ``MjvScene`` (rendering only)."""
    if scn.ngeom >= scn.maxgeom:
        return
    g = scn.geoms[scn.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, dtype=np.float32))
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, float(radius), np.asarray(a, float),
                         np.asarray(b, float))
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scn.ngeom += 1


def string_segments(T_world_obj: np.ndarray, anchors: np.ndarray, tops: np.ndarray, lower: float,
                    scale: float = 1.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(top, bottom) of each string; ``lower`` in [0, 1] is how far they have come down."""
    pts = (T_world_obj[:3, :3] @ (scale * anchors).T).T + T_world_obj[:3, 3]
    return [(top, top + lower * (p - top)) for top, p in zip(tops, pts)]


class SimVideo(VideoPlugin):
    version = "1"

    def __init__(self, n_frames: int = 81, fps: float = 16.0, failure_rate: float = 0.15, string_count: int = 4,
                 string_radius: float = 0.0015, **kw):
        super().__init__(n_frames=n_frames, fps=fps, failure_rate=failure_rate, string_count=string_count,
                         string_radius=string_radius, **kw)
        self.n_frames, self.fps = int(n_frames), float(fps)
        self.failure_rate, self.string_count = float(failure_rate), int(string_count)
        self.string_radius = float(string_radius)

    def generate(self, capture: Capture, scene: int, prompts: Prompts, task: dict, seed: int,
                 failure: str | None = None) -> Video:
        """``failure`` forces a failure kind ("" for none); by default one is drawn at ``failure_rate``."""
        task = plain(task)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(scene)]))
        ct = capture.truth or {}
        T_start = (np.asarray(ct["T_world_grasp"][scene]) if "T_world_grasp" in ct
                   else sample_scenes(task, scene + 1)[scene])
        T_target = np.asarray(ct.get("T_world_target", target_pose(task)))
        H, W = capture.camera.height, capture.camera.width
        world = cached_world(task, H, W)

        grasp, info = puppet_path(T_start, T_target, task, rng, self.n_frames, self.fps)
        poses = {"grasp": grasp, "target": np.repeat(T_target[None], self.n_frames, axis=0)}
        draw = rng.uniform() < self.failure_rate
        kind = failure if failure is not None else (FAILURES[int(rng.integers(len(FAILURES)))] if draw else "")
        finfo: dict = {}
        if kind:
            poses, finfo = inject_failure(poses, kind, rng, task)

        anchors = objects.anchors(task["grasp"], self.string_count)
        spread = rng.normal(scale=0.05, size=(self.string_count, 2))
        times = np.arange(self.n_frames) / self.fps
        t_attach = info["phases"]["attach"][1]
        frames = np.empty((self.n_frames, H, W, 3), dtype=np.uint8)
        for k, t in enumerate(times):
            Tg = poses["grasp"][k]
            world.set_pose("target", poses["target"][k])
            world.set_pose("grasp", Tg)
            eff = morph_effects(finfo, k)
            scale = (eff or {}).get("scale") or 1.0
            c = Tg[:3, 3]
            tops = np.column_stack([c[0] + spread[:, 0], c[1] + spread[:, 1],
                                    np.full(self.string_count, c[2] + 1.8)])
            # the strings come down from just above the frame while the object is still
            lower = 0.75 + 0.25 * float(np.clip(t / (0.85 * t_attach), 0.0, 1.0))
            segs = string_segments(Tg, anchors, tops, lower, scale)

            def decorate(scn, segs=segs):
                for a, b in segs:
                    add_capsule(scn, a, b, self.string_radius)

            frames[k] = world.render_rgb(decorate=decorate, effects=eff)
        truth = {
            "fps": self.fps, "times": times, "poses": poses, "T_world_cam": world.T_world_cam.copy(),
            "failure": kind, "failure_info": finfo, "scene": int(scene), "task": task,
            "phases": info["phases"], "peak": info["peak"], "T_world_goal": info["T_world_goal"],
            "width": W, "height": H, "seed": int(seed),
        }
        return Video(frames=frames, fps=self.fps, scene=int(scene), truth=truth)
