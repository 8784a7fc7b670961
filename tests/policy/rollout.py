"""Closed-loop rollout of a policy runner in the relative pose space (pred[0] becomes the next obs)."""
from __future__ import annotations

import numpy as np

from registry.se3 import distance


def rollout(runner, T_start: np.ndarray, max_steps: int = 30, stop: float = 0.95):
    """Re-plan from the current pose until the progress head says ``> stop``; returns the final pose,
    its progress, the number of executed moves and the visited poses."""
    T, path = np.asarray(T_start), [np.asarray(T_start)]
    progress = 0.0
    for step in range(max_steps + 1):
        poses, progress = runner.predict(T)
        if progress > stop or step == max_steps:
            return T, progress, step, np.stack(path)
        T = poses[0]
        path.append(T)


def goal_error(T: np.ndarray, T_goal: np.ndarray) -> tuple[float, float]:
    """Translation (m) and rotation (deg) from the goal."""
    dt, dr = distance(T, T_goal)
    return dt, float(np.degrees(dr))
