"""Plain motion primitives on a ``RobotHandle`` (used by the shared evaluation loop).

Each takes ``step``: a callable that advances the simulation by one physics step (the scene owner provides
it, so these functions depend on no particular world class), and ``dt``, the physics time step (default:
``handle.timestep``). They use the ``RobotHandle`` contract only, so they drive any robot plugin.

    targets  q0 ──min-jerk──► q_goal          (duration)     then hold q_goal until settled or timeout
    ee path  T_start ──straight line + slerp──► T_goal: IK at n waypoints (all solved before moving)
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from registry import se3
from registry.contracts import RobotHandle


def min_jerk(s: np.ndarray | float) -> np.ndarray | float:
    """Min-jerk time scaling on [0, 1] (zero velocity and acceleration at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5


MAX_JOINT_SPEED = 0.6  # rad/s: moves are slowed to this on their fastest joint (the arm's torque limits
#                        and damping cap what position actuators can track)


def _paced(duration: float, travel: float, max_speed: float | None) -> float:
    """``duration``, stretched so that no joint must move faster than ``max_speed`` on average."""
    return max(duration, travel / max_speed) if max_speed else duration


def _dt(handle: RobotHandle, dt: float | None) -> float:
    return float(handle.timestep if dt is None else dt)


def settle(step: Callable[[], None], handle, q_goal: np.ndarray | None = None, tol: float = 2e-3,
           vel_tol: float = 2e-2, timeout: float = 1.0, dt: float | None = None) -> bool:
    """Step until the arm is within ``tol`` (rad) of ``q_goal`` and slower than ``vel_tol`` (rad/s)."""
    dt = _dt(handle, dt)
    qg = handle.target() if q_goal is None else q_goal
    for _ in range(max(1, int(round(timeout / dt)))):
        if np.max(np.abs(handle.q() - qg)) < tol and np.max(np.abs(handle.qd())) < vel_tol:
            return True
        step()
    return False


def hold(step: Callable[[], None], handle, duration: float, dt: float | None = None) -> None:
    """Keep the current targets for ``duration`` seconds."""
    for _ in range(int(round(duration / _dt(handle, dt)))):
        step()


def move_to(step: Callable[[], None], handle, q_goal: np.ndarray, duration: float = 1.0,
            q_start: np.ndarray | None = None, settle_timeout: float = 1.0, tol: float = 2e-3,
            dt: float | None = None, max_speed: float | None = MAX_JOINT_SPEED) -> bool:
    """Min-jerk joint-space move to ``q_goal`` over ``duration`` s, then wait to settle.

    Returns whether the arm settled within ``tol`` of ``q_goal`` before ``settle_timeout``.
    """
    dt = _dt(handle, dt)
    q0 = handle.q() if q_start is None else np.asarray(q_start, float)
    q_goal = np.asarray(q_goal, float)
    duration = _paced(duration, float(np.abs(q_goal - q0).max()), max_speed)
    n = max(1, int(round(duration / dt)))
    for i in range(1, n + 1):
        handle.command(q0 + min_jerk(i / n) * (q_goal - q0))
        step()
    return settle(step, handle, q_goal, tol=tol, timeout=settle_timeout, dt=dt)


def plan_ee_linear(handle, T_start: np.ndarray, T_goal: np.ndarray, n_waypoints: int = 10,
                   q_init: np.ndarray | None = None, max_joint_jump: float = 0.5) -> np.ndarray | None:
    """Joint waypoints (n_waypoints + 1 x n) along the straight Cartesian path, or None if IK fails
    anywhere (or jumps by more than ``max_joint_jump`` rad between waypoints: a branch flip)."""
    q = handle.q() if q_init is None else np.asarray(q_init, float)
    poses = se3.interpolate(T_start, T_goal, np.linspace(0.0, 1.0, n_waypoints + 1))
    qs = []
    for T in poses:
        q_next = handle.ik(T, q)
        if q_next is None:
            return None
        if qs and np.max(np.abs(q_next - qs[-1])) > max_joint_jump:
            return None
        qs.append(q_next)
        q = q_next
    return np.array(qs)


def follow(step: Callable[[], None], handle, qs: np.ndarray, duration: float, settle_timeout: float = 1.0,
           tol: float = 2e-3, dt: float | None = None, max_speed: float | None = MAX_JOINT_SPEED) -> bool:
    """Track joint waypoints ``qs`` (equally spaced in path parameter) with min-jerk timing."""
    dt = _dt(handle, dt)
    qs = np.asarray(qs, float)
    travel = float(np.abs(np.diff(np.vstack([handle.q(), qs]), axis=0)).sum(axis=0).max())
    duration = _paced(duration, travel, max_speed)
    n = max(1, int(round(duration / dt)))
    grid = np.linspace(0.0, 1.0, len(qs))
    for i in range(1, n + 1):
        s = float(min_jerk(i / n))
        handle.command(np.array([np.interp(s, grid, qs[:, k]) for k in range(qs.shape[1])]))
        step()
    return settle(step, handle, qs[-1], tol=tol, timeout=settle_timeout, dt=dt)


def move_ee_linear(step: Callable[[], None], handle, T_start: np.ndarray, T_goal: np.ndarray,
                   duration: float = 1.0, n_waypoints: int = 10, settle_timeout: float = 1.0,
                   dt: float | None = None) -> bool:
    """Move the grasp frame along a straight line (slerp in rotation) from ``T_start`` to ``T_goal``.

    IK is solved for every waypoint before the arm moves; returns False (and does not move) when it fails.
    """
    qs = plan_ee_linear(handle, T_start, T_goal, n_waypoints)
    if qs is None:
        return False
    follow(step, handle, qs, duration, settle_timeout=settle_timeout, dt=dt)
    return True


def actuate_gripper(step: Callable[[], None], handle, close: bool, duration: float = 0.5,
                    dt: float | None = None) -> float:
    """Open or close the gripper and wait ``duration`` s; returns the opening reached."""
    handle.grip(close)
    hold(step, handle, duration, dt)
    return handle.gripper_opening()
