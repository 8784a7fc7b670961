"""Scripted policies, grasp planners and fixtures for the evaluation-loop tests (tests/sim/test_episode.py,
tests/sim/test_evaluator.py). Nothing here is learned: each runner implements ``PolicyRunner`` alone."""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import conf  # noqa: E402
import registry  # noqa: E402
from plugins.sim.puppet import via_pose  # noqa: E402
from plugins.sim.task import goal_pose, read_task  # noqa: E402
from plugins.sim.world import SimWorld  # noqa: E402
from registry import se3  # noqa: E402
from registry.artifacts import Prompts  # noqa: E402
from registry.contracts import GraspPlugin, PolicyRunner  # noqa: E402

CAUSES = {"grasp_failed", "ik_unreachable", "slip", "timeout", "predicate_missed", "target_knocked", "track_lost"}
HORIZON = 4


def fixtures(task: dict):
    """Meshes and prompts of a loaded task, as the pipeline would hand them to the evaluator."""
    w = SimWorld(task)
    g, t = task["grasp"]["name"], task["target"]["name"]
    meshes = {g: w.mesh("grasp"), t: w.mesh("target")}
    w.close()
    return meshes, Prompts(base=task["prompt"], extended=task["prompt"], grasp=g, target=t)


def antipodal(**overrides) -> GraspPlugin:
    return registry.load("grasp", "antipodal", **{**conf.options("grasp", "antipodal"), **overrides})


def evaluator(**overrides):
    """evaluator=sim; observing the simulator's poses unless told (``observe="camera"``), the episodes in
    this process unless told (a test's patches do not reach a worker process)."""
    return registry.load("evaluator", "sim", **{**conf.options("evaluator", "sim"), "observe": "sim", "workers": 1,
                                                **overrides})


def place_task() -> dict:
    return read_task("place")


def _pad(poses: list[np.ndarray]) -> np.ndarray:
    poses = list(poses)[:HORIZON]
    return np.stack(poses + [poses[-1]] * (HORIZON - len(poses)))


class KeyframePolicy(PolicyRunner):
    """An oracle: from the first pose it observes after ``reset``, a keyframed path in the target frame
    (lift, to the final action's via point at the goal's orientation, straight to the goal), densified
    to ``step`` m. Each prediction: the path from the keyframe nearest the observation on, progress
    rising to 1 at the goal. ``noise`` (m): Gaussian noise on the predicted positions, drawn from a
    generator seeded only by ``reset`` (so an episode's predictions depend on its seed alone).
    ``above_goal`` (m): the path ends that high above the goal (the object is let go there and drops)."""

    def __init__(self, task: dict, step: float = 0.03, lift: float = 0.10, noise: float = 0.0,
                 above_goal: float = 0.0):
        self.task, self.step, self.lift, self.noise = task, float(step), float(lift), float(noise)
        self.above_goal = float(above_goal)
        self.seeds: list[int] = []
        self.reset(0)
        self.seeds.clear()

    def reset(self, seed: int) -> None:
        self.seeds.append(int(seed))
        self.rng = np.random.default_rng(int(seed))
        self.path: np.ndarray | None = None
        self.calls = 0

    def _build(self, rel0: np.ndarray) -> np.ndarray:
        G, via = se3.trans(z=self.above_goal) @ goal_pose(self.task), via_pose(self.task)
        up = rel0.copy()
        up[2, 3] = max(rel0[2, 3], via[2, 3]) + self.lift
        above = via.copy()
        above[2, 3] = up[2, 3]
        keys = [rel0, up, above, via, G]
        path = [rel0]
        for a, b in zip(keys[:-1], keys[1:]):
            dt, dr = se3.distance(a, b)
            n = max(1, int(np.ceil(max(dt / self.step, dr / 0.3))))
            path += [se3.interpolate(a, b, (k + 1) / n) for k in range(n)]
        return np.stack(path)

    def predict(self, T_target_grasp: np.ndarray) -> tuple[np.ndarray, float]:
        rel = np.asarray(T_target_grasp, float)
        self.calls += 1
        if self.path is None:
            self.path = self._build(rel)
        d = [se3.distance(rel, P) for P in self.path]
        cost = np.array([dt + 0.05 * dr for dt, dr in d])
        k = int(np.flatnonzero(cost <= cost.min() + 1e-9)[-1])  # ties: the later keyframe
        last = len(self.path) - 1
        pred = _pad([self.path[min(k + 1 + j, last)] for j in range(HORIZON)]).copy()
        if self.noise > 0:
            pred[:, :3, 3] += self.rng.normal(0.0, self.noise, (HORIZON, 3))
        return pred, float(min(k + 1, last) / last)


class ConstantPolicy(PolicyRunner):
    """Predicts ``f(rel)`` for every pose of the horizon with a fixed progress."""

    def __init__(self, f, progress: float):
        self.f, self.progress, self.seeds = f, float(progress), []

    def reset(self, seed: int) -> None:
        self.seeds.append(int(seed))

    def predict(self, T_target_grasp: np.ndarray) -> tuple[np.ndarray, float]:
        return _pad([self.f(np.asarray(T_target_grasp, float))]), self.progress


class NoGrasps(GraspPlugin):
    def propose(self, mesh, T_world_obj, target_mesh, T_world_target, final_poses, gripper):
        return []
