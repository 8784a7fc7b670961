"""Initial scenes: poses of the grasped object resting upright on the table, uniform in the task's
``scenes.region`` (x, y, yaw), clear of the target by ``scenes.min_clearance``.

* Demo scenes (``held_out=False``, ``seed=0``): one stream from ``default_rng(demo_seed)``, each draw
  rejected until it is clear (the capture's scenes; unchanged, so cached demos stay valid).
* Every other set (held-out ones, or demos of another ``seed``): scene ``i`` is drawn (with rejection)
  from its own child ``i`` of ``SeedSequence([base, seed])``, ``base`` being ``eval_seed`` (held out) or
  ``demo_seed``. So another ``seed`` draws another set, and scene ``i`` does not depend on ``n``.
"""
from __future__ import annotations

import numpy as np

from plugins.sim import objects
from plugins.sim.task import load_task, target_pose
from registry import se3

MAX_TRIES = 10000  # draws per scene before the region is declared too close to the target


class _Clearance:
    """``footprint_clearance`` of one task, its meshes measured once."""

    def __init__(self, task: dict):
        self.T_tw = se3.inv(target_pose(task))
        self.lo, self.hi = objects.mesh(task["target"]).bounds
        self.radius = objects.footprint_radius(task["grasp"])

    def __call__(self, T_world_grasp: np.ndarray) -> float:
        p = (self.T_tw @ T_world_grasp)[:2, 3]
        d = np.maximum(np.maximum(self.lo[:2] - p, p - self.hi[:2]), 0.0)
        return float(np.linalg.norm(d) - self.radius)


def footprint_clearance(task: dict, T_world_grasp: np.ndarray) -> float:
    """Gap between the grasped object's footprint disc and the target's footprint rectangle."""
    return _Clearance(task)(T_world_grasp)


def _draw(task: dict, clearance: _Clearance, rng: np.random.Generator) -> np.ndarray | None:
    """One clear ``T_world_grasp`` from ``rng`` (None after MAX_TRIES draws)."""
    sc = task["scenes"]
    reg, clear = sc["region"], float(sc["min_clearance"])
    for _ in range(MAX_TRIES):
        x, y, yaw = (rng.uniform(*reg[k]) for k in ("x", "y", "yaw"))
        T = se3.from_spec({"xyz": [x, y, 0.0], "yaw": yaw})
        if clearance(T) >= clear:
            return T
    return None


def sample_scenes(task: dict, n: int, held_out: bool = False, seed: int = 0) -> list[np.ndarray]:
    """``n`` initial ``T_world_grasp`` poses (see the module's docstring for which draws)."""
    task = load_task(task, require_success=False)
    sc = task["scenes"]
    clearance = _Clearance(task)
    if not held_out and int(seed) == 0:
        rng = np.random.default_rng(int(sc["demo_seed"]))
        draws = [_draw(task, clearance, rng) for _ in range(int(n))]
    else:
        base = int(sc["eval_seed"] if held_out else sc["demo_seed"])
        children = np.random.SeedSequence([base, int(seed)]).spawn(int(n))
        draws = [_draw(task, clearance, np.random.default_rng(c)) for c in children]
    if any(T is None for T in draws):
        raise RuntimeError(f"cannot sample scenes for task '{task['name']}': region too close to the target")
    return draws
