"""The task's physical success predicate, on the simulator state (the seed's Section 3.5 judges by eye)."""
from __future__ import annotations

import numpy as np

from plugins.sim.vessels import inside
from plugins.sim.task import POSE_TOLERANCES, goal_pose, load_task, target_pose
from registry import se3


def _within(value: float, tol: float | None) -> bool:
    return tol is None or value <= float(tol)


TARGET_UPRIGHT_DEG = 10.0  # a target tilted further than this from how it stood has been knocked over


def knocked_over(err: dict[str, float]) -> bool:
    return err.get("target_tilt_deg", 0.0) > TARGET_UPRIGHT_DEG


def target_moved(task: dict, world) -> dict[str, float]:
    """How far the target is from where it was set out (a push in the rollout can move it): its shift on
    the table (m) and its tilt (deg)."""
    T_moved = se3.inv(target_pose(task)) @ world.pose("target")
    return {"target_shift_m": float(np.linalg.norm(T_moved[:2, 3])),
            "target_tilt_deg": float(np.degrees(np.arccos(np.clip(T_moved[2, 2], -1.0, 1.0))))}


def success(task: dict, world, settle: float = 0.0) -> tuple[bool, dict[str, float]]:
    """Physical predicate on ``world`` (a ``SimWorld``; settle first, or pass ``settle`` seconds).

    Pose checks (when ``success`` gives any of xy_tol, z_tol, tilt_tol_deg, yaw_tol_deg): the grasped
    object's pose in the target frame against ``task.goal``: xy within ``xy_tol``, z within ``z_tol`` (for
    place: the bottom rests on the base), upright within ``tilt_tol_deg`` (angle between the object's and
    the goal's z axes), yaw within ``yaw_tol_deg``; and the object nearly still (``max_speed``,
    ``max_ang_speed``: resting, not falling). Particle check (``particles_inside``): at least that
    fraction of the particles lies in the target's cavity (pour). The target must stand within
    ``TARGET_UPRIGHT_DEG`` of how it was set out (``target_tilt_deg``; ``target_shift_m`` is recorded). The task is loaded (plugins.sim.task):
    a misspelt or missing tolerance is an error, never a check skipped."""
    task = load_task(task)
    if settle > 0:
        world.settle(settle)
    tol = task["success"]
    T_tg = se3.inv(world.pose("target")) @ world.pose("grasp")
    G = goal_pose(task)
    d = T_tg[:3, 3] - G[:3, 3]
    cos_tilt = float(np.clip(T_tg[:3, 2] @ G[:3, 2], -1.0, 1.0))
    tilt = float(np.degrees(np.arccos(cos_tilt)))
    dR = G[:3, :3].T @ T_tg[:3, :3]
    yaw = float(np.degrees(abs(np.arctan2(dR[1, 0], dR[0, 0]))))
    v, w = world.velocity("grasp")
    err = {"xy_err": float(np.linalg.norm(d[:2])), "z_err": float(abs(d[2])), "tilt_deg": tilt,
           "yaw_err_deg": yaw, "speed": v, "ang_speed": w}
    ok = True
    if any(tol[k] is not None for k in POSE_TOLERANCES):
        ok = (_within(err["xy_err"], tol["xy_tol"]) and _within(err["z_err"], tol["z_tol"])
              and _within(tilt, tol["tilt_tol_deg"]) and _within(yaw, tol["yaw_tol_deg"])
              and _within(v, tol["max_speed"]) and _within(w, tol["max_ang_speed"]))
    err.update(target_moved(task, world))  # knocked over, the task has failed
    ok = ok and not knocked_over(err)
    if tol["particles_inside"] is not None:
        if not world.n_particles:
            raise ValueError(f"task '{task['name']}': success.particles_inside needs a world built with "
                             "particles (SimWorld(..., particles=True)) and task.particles.count > 0")
        p = world.particle_positions()
        T_wt = world.pose("target")
        p_t = (p - T_wt[:3, 3]) @ T_wt[:3, :3]
        err["particles_inside"] = float(inside(task["target"], p_t).mean())
        ok = ok and err["particles_inside"] >= float(tol["particles_inside"])
    return bool(ok), err
