"""video=sim: the stand-in for the generative video model. From an initial scene, the grasped object is
carried by visible strings along a randomised puppet path (plugins.sim.puppet) to the task's goal pose
relative to the target, with failures injected at ``failure_rate`` and labelled in the hidden truth.

The strings are thin semi-transparent capsules appended to the renderer's scene (never physics), from
far above the top of the frame to attachment points on the object; they come down while the object is
still, during the attach phase.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from plugins.sim import objects
from plugins.sim.puppet import FAILURES, inject_failure, morph_effects, puppet_path
from plugins.sim.replay import cached_world
from plugins.sim.scenes import sample_scenes
from plugins.sim.task import load_task, target_pose
from registry import se3
from registry.artifacts import Capture, Prompts, Video
from registry.contracts import VideoPlugin
from registry.options import check

HAND_ABOVE = np.array([0.0, 0.0, 0.3])  # metres above the object's origin: the strings run up past it
STRING_RGBA = np.array([0.9, 0.9, 0.85, 0.55], dtype=np.float32)
SKIN_RGBA = np.array([0.87, 0.62, 0.5, 1.0], dtype=np.float32)  # named "orange" by the palette


def hand_capsules(T_world_hand: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """A hand-like shape (palm and five fingers, (from, to, radius) in the world), fingers pointing down
    along the hand's -z, as a puppeteer's hand above the strings."""
    parts = [((0.0, 0.0, 0.02), (0.0, 0.0, -0.04), 0.035)]  # the palm
    for i, x in enumerate((-0.03, -0.01, 0.01, 0.03)):
        parts.append(((x, 0.0, -0.05), (x, 0.0, -0.11 + 0.01 * abs(i - 1.5)), 0.009))
    parts.append(((0.04, 0.0, -0.02), (0.07, 0.0, -0.06), 0.01))  # the thumb
    out = []
    for a, b, r in parts:
        out.append((se3.apply(T_world_hand, np.array([a]))[0], se3.apply(T_world_hand, np.array([b]))[0], r))
    return out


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
    version = "2"

    @dataclass(frozen=True)
    class Options:
        n_frames: int = 81
        fps: float = 16.0
        failure_rate: float = 0.2  # share of videos with an injected, labelled failure
        hand_rate: float = 0.25  # share of videos with a skin-coloured hand over the strings (a distractor)
        string_count: int = 4
        string_radius: float = 0.0015  # metres

        def __post_init__(self):
            check(self.n_frames >= 2, "n_frames", f"must be >= 2, got {self.n_frames}")
            check(self.fps > 0, "fps", f"must be > 0, got {self.fps}")
            for k in ("failure_rate", "hand_rate"):
                check(0.0 <= getattr(self, k) <= 1.0, k, f"must be in [0, 1], got {getattr(self, k)}")
            check(self.string_count >= 1, "string_count", f"must be >= 1, got {self.string_count}")
            check(self.string_radius > 0, "string_radius", f"must be > 0, got {self.string_radius}")

    def generate(self, capture: Capture, scene: int, prompts: Prompts, task: dict, seed: int,
                 failure: str | None = None) -> Video:
        """``failure`` forces a failure kind ("" for none); by default one is drawn at ``failure_rate``."""
        o = self.opts
        task = load_task(task, require_success=False)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(scene)]))
        ct = capture.truth or {}
        T_start = (np.asarray(ct["T_world_grasp"][scene]) if "T_world_grasp" in ct
                   else sample_scenes(task, scene + 1)[scene])
        T_target = np.asarray(ct.get("T_world_target", target_pose(task)))
        H, W = capture.camera.height, capture.camera.width
        world = cached_world(task, H, W)

        grasp, info = puppet_path(T_start, T_target, task, rng, o.n_frames, o.fps)
        poses = {"grasp": grasp, "target": np.repeat(T_target[None], o.n_frames, axis=0)}
        draw = rng.uniform() < o.failure_rate
        kind = failure if failure is not None else (FAILURES[int(rng.integers(len(FAILURES)))] if draw else "")
        finfo: dict = {}
        if kind:
            poses, finfo = inject_failure(poses, kind, rng, task)

        # drawn after everything above, so a video's path and failure do not depend on hand_rate
        hand = np.random.default_rng(np.random.SeedSequence([int(seed), int(scene), 7])).uniform() < o.hand_rate
        R_hand = world.T_world_cam[:3, :3] @ se3.rot("x", np.pi / 2)[:3, :3]  # fingers down, palm to the camera
        anchors = objects.anchors(task["grasp"], o.string_count)
        spread = rng.normal(scale=0.05, size=(o.string_count, 2))
        times = np.arange(o.n_frames) / o.fps
        t_attach = info["phases"]["attach"][1]
        frames = np.empty((o.n_frames, H, W, 3), dtype=np.uint8)
        for k, t in enumerate(times):
            Tg = poses["grasp"][k]
            world.set_pose("target", poses["target"][k])
            world.set_pose("grasp", Tg)
            eff = morph_effects(finfo, k)
            scale = (eff or {}).get("scale") or 1.0
            c = Tg[:3, 3]
            tops = np.column_stack([c[0] + spread[:, 0], c[1] + spread[:, 1],
                                    np.full(o.string_count, c[2] + 1.8)])
            # the strings come down from just above the frame while the object is still
            lower = 0.75 + 0.25 * float(np.clip(t / (0.85 * t_attach), 0.0, 1.0))
            segs = string_segments(Tg, anchors, tops, lower, scale)

            # the hand comes down with the strings (from out of the frame: frame 0 is the captured scene)
            T_hand = se3.make(R_hand, c + HAND_ABOVE + [0.0, 0.0, 4.0 * (1.0 - lower)]) if hand else None

            def decorate(scn, segs=segs, T_hand=T_hand):
                for a, b in segs:
                    add_capsule(scn, a, b, o.string_radius)
                for a, b, r in (hand_capsules(T_hand) if T_hand is not None else []):
                    add_capsule(scn, a, b, r, SKIN_RGBA)

            frames[k] = world.render_rgb(decorate=decorate, effects=eff)
        truth = {
            "fps": o.fps, "times": times, "poses": poses, "T_world_cam": world.T_world_cam.copy(),
            "failure": kind, "failure_info": finfo, "hand": bool(hand), "scene": int(scene), "task": task,
            "phases": info["phases"], "peak": info["peak"], "T_world_goal": info["T_world_goal"],
            "width": W, "height": H, "seed": int(seed),
        }
        return Video(frames=frames, fps=o.fps, scene=int(scene), truth=truth)
