"""The approach and grasp of an episode (the seed's Section 3.5, first stage): the object seen and set
down on the table, the policy's open-loop plan, grasps proposed on the object's mesh and the first one
the arm can take and carry through (``plugins/sim/planning.py``), pre-grasp, straight approach, close.
Fingers that close on nothing open, back off and try another grasp."""
from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from plugins.robot import motion
from plugins.sim.holding import Held
from plugins.sim.observe import TrackLost, TruthObserver
from plugins.sim.planning import PREGRASP, choose_grasp, plan_open_loop
from plugins.sim.recorder import Recorder
from registry import se3
from registry.artifacts import Episode, Mesh, Prompts
from registry.contracts import GraspPlugin, PolicyRunner, RobotHandle

if TYPE_CHECKING:
    from plugins.sim.episode import Limits

log = logging.getLogger("marionette.eval")


def on_table(T_world_obj: np.ndarray, mesh: Mesh, table_z: float = 0.0) -> np.ndarray:
    """The pose moved vertically so that the mesh's lowest point is on the table."""
    low = se3.apply(T_world_obj, np.asarray(mesh.vertices, dtype=float))[:, 2].min()
    out = np.array(T_world_obj, dtype=float, copy=True)
    out[2, 3] += table_z - low
    return out


def approach_and_grasp(world, seen: TruthObserver, handle: RobotHandle, policy: PolicyRunner, grasp: GraspPlugin,
                       meshes: dict[str, Mesh], prompts: Prompts, rec: Recorder, lim: Limits, policy_seed: int):
    """Grasp the object; ``(Held, None)`` when held, else ``(None, failed Episode)``. Fingers that close
    on nothing (what the gripper senses) open, the hand backs off along its approach, and the object is
    seen and grasped again, up to ``lim.grasp_attempts`` times, never the same way twice (a pinch of a
    mug's wall or handle misses by the centimetre the tracker is off; the next grasp may not)."""
    missed: list[np.ndarray] = []  # T_obj_ee of the grasps that closed on nothing
    T_world_obj = None
    for attempt in range(1, lim.grasp_attempts + 1):
        held, failed, closed_on_nothing, T_world_obj = attempt_grasp(world, seen, handle, policy, grasp, meshes,
                                                                     prompts, rec, lim, policy_seed, missed,
                                                                     T_world_obj)
        if closed_on_nothing is None or attempt == lim.grasp_attempts:
            break
        missed.append(closed_on_nothing.T_obj_ee)
        log.info("grasp %d closed on nothing: backing off for another", attempt)
        back_off(rec, handle)
    if held is not None:
        held.attempts = attempt
    else:
        failed.final_error["grasp_attempts"] = float(attempt)
    return held, failed


def back_off(rec: Recorder, handle: RobotHandle) -> None:
    """Open the fingers and withdraw the hand along its approach to the pre-grasp distance."""
    rec.phase = "approach"
    motion.actuate_gripper(rec.step, handle, close=False, duration=0.4)
    T = handle.ee_pose()
    motion.move_ee_linear(rec.step, handle, T, T @ se3.trans(z=-PREGRASP), duration=0.8, n_waypoints=4,
                          settle_timeout=0.3)


def unlike(grasps, missed: list[np.ndarray], pos_m: float = 0.015, axis_deg: float = 45.0):
    """The grasps not within ``pos_m`` and ``axis_deg`` (approach axis) of one that missed."""
    def near(g, T):
        return (np.linalg.norm(g.T_obj_ee[:3, 3] - T[:3, 3]) < pos_m
                and g.T_obj_ee[:3, 2] @ T[:3, 2] > np.cos(np.radians(axis_deg)))
    return [g for g in grasps if not any(near(g, T) for T in missed)]


def attempt_grasp(world, seen: TruthObserver, handle: RobotHandle, policy: PolicyRunner, grasp: GraspPlugin,
                  meshes: dict[str, Mesh], prompts: Prompts, rec: Recorder, lim: Limits, policy_seed: int,
                  missed: list[np.ndarray], T_world_last: np.ndarray | None):
    """One approach and grasp: ``(Held, None, None, pose)`` when held, ``(None, Episode, grasp, pose)``
    when the fingers closed on nothing (the grasp tried), ``(None, Episode, None, pose)`` for any other
    failure; ``pose`` is where the object was last seen."""
    T_world_target = seen.pose("target")  # observed once: the target stays still
    # at rest, the object stands on the table: a tracker's error in height would sink a flat object's
    # low pinches into the table (or float them), so the seen pose is set down on it
    try:
        T_world_obj = on_table(seen.pose("grasp"), meshes[prompts.grasp])
    except TrackLost:
        if T_world_last is None:  # nothing seen before: the episode cannot start
            raise
        T_world_obj = T_world_last  # the hand backing off still hides it: where it was seen
    rel0 = se3.inv(T_world_target) @ T_world_obj
    grasp_body, target_body = world.body_id("grasp"), world.body_id("target")
    seen_target = [(meshes[prompts.target], T_world_target)]  # the arm avoids the target it perceives
    for attempt in range(lim.resample + 1):  # no grasp carries the object along this plan: another sample
        plan = plan_open_loop(policy, rel0, lim.progress_done, lim.max_steps)
        final_world = np.stack([T_world_target @ T for T in plan[-5:]])
        grasps = unlike(grasp.propose(meshes[prompts.grasp], T_world_obj, meshes[prompts.target], T_world_target,
                                      final_world, handle.gripper), missed)
        chosen = grasps and choose_grasp(handle, grasps, T_world_obj, np.stack([T_world_target @ T for T in plan]),
                                         avoid=lambda q: handle.arm_collides(q, [grasp_body, target_body], seen_target),
                                         pass_over=lim.pass_over)
        if chosen:
            if attempt:
                log.info("no grasp carried the object along the first plan: plan sample %d did", attempt + 1)
            break
    policy.reset(policy_seed)  # the closed loop starts afresh: the first step repeats the first plan's first
    if not grasps:
        return None, Episode(False, "grasp_failed", 0, {"grasps": 0.0}), None, T_world_obj
    if not chosen:
        return None, Episode(False, "ik_unreachable", 0, {"grasps": float(len(grasps))}), None, T_world_obj
    g, q_pre, _ = chosen
    log.info("grasp %d of %d: width %.3f m, approach %s", next(i for i, x in enumerate(grasps) if x is g) + 1,
             len(grasps), g.width, np.round(T_world_obj[:3, :3] @ g.T_obj_ee[:3, 2], 2))
    rec.phase = "approach"
    motion.move_to(rec.step, handle, q_pre, duration=1.0, settle_timeout=0.5)
    try:
        T_world_obj = on_table(seen.pose("grasp", guess=T_world_obj), meshes[prompts.grasp])
    except TrackLost:  # the hand above it hides it: it has not moved since it was seen
        pass
    T_grasp = T_world_obj @ g.T_obj_ee
    if not motion.move_ee_linear(rec.step, handle, handle.ee_pose(), T_grasp, duration=1.0, n_waypoints=8,
                                 settle_timeout=0.5):
        return None, Episode(False, "ik_unreachable", 0), None, T_world_obj
    rec.phase = "grasp"
    motion.actuate_gripper(rec.step, handle, close=True, duration=0.6)
    if handle.gripper_opening() < 0.3 * g.width or not handle.touching(grasp_body):
        return None, Episode(False, "grasp_failed", 0, {"opening": handle.gripper_opening()}), g, T_world_obj
    planned = handle.ee_pose() @ se3.inv(g.T_obj_ee)  # where the fingers closed on it
    try:
        T_world_obj = seen.pose("grasp", guess=planned)
    except TrackLost:  # the fingers hide it: it is where they closed
        T_world_obj = planned
    held = Held(se3.inv(handle.ee_pose()) @ T_world_obj, g.width, grasp_body, lim.reanchor_after)
    return held, None, None, T_world_obj
