"""One evaluation episode in the MuJoCo world, the seed's three stages on any robot (Section 3.5):

    approach and grasp : grasp proposals on the object's mesh, filtered by the sphere check at the
                         planned 95%-progress pose and the 4 before it; pre-grasp, straight approach, close
    object manipulation: the held object's pose relative to the target's first pose, predict 4 poses,
                         execute the first (its SE(3) change mapped onto the end effector, IK), re-observe;
                         until the predicted progress exceeds ``progress_done``. Held, the object's pose
                         is the hand's times the grasp, re-measured when the camera sees it has moved
                         in the fingers (``Held``)
    retract and reset  : release (or return the object), back off along the approach, go home, settle;
                         then the task's physical success predicate on the simulator state

Only the robot's handle is robot-specific; it is used through its contract alone.
Object poses come from an observer (``plugins/sim/observe.py``: the camera with the configured segmenter
and tracker, or the simulator's truth), in the frames of the meshes the pipeline built (a reconstructed
mesh has its own frame). When the tracker loses the object before the grasp, the episode fails with
``track_lost``; held, the hand still knows where it is.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import mujoco
import numpy as np

from plugins.robot import motion
from plugins.sim.planning import PREGRASP, choose_grasp, plan_open_loop, still_predicted
from plugins.sim.recorder import Recorder
from plugins.sim.observe import TrackLost, TruthObserver
from plugins.sim.success import success
from registry import se3, symmetry
from registry.artifacts import Episode, Mesh, Prompts
from registry.contracts import GraspPlugin, PolicyRunner, RobotHandle
from registry.options import check

log = logging.getLogger("marionette.eval")


@dataclass(frozen=True)
class Limits:
    """How an episode runs (the options of ``evaluator=sim``)."""

    max_steps: int = 40  # policy steps before an episode times out
    progress_done: float = 0.95  # the move phase ends once the predicted progress exceeds this
    settle_seconds: float = 1.0  # after the retract, before the success predicate
    speed: float = 0.12  # m/s of the end effector while following the policy
    observe: str = "camera"  # camera: the segmenter and an online tracker on the camera; sim: the simulator's poses
    reanchor_after: int = 3  # held: the grasp is measured again once seen elsewhere this many steps in a row (0: never)
    grasp_attempts: int = 3  # fingers closed on nothing: back off and grasp again, this many tries in all

    def __post_init__(self):
        check(self.max_steps >= 1, "max_steps", f"must be >= 1, got {self.max_steps}")
        check(0.0 < self.progress_done <= 1.0, "progress_done", f"must be in (0, 1], got {self.progress_done}")
        check(self.settle_seconds >= 0.0, "settle_seconds", f"must be >= 0, got {self.settle_seconds}")
        check(self.speed > 0.0, "speed", f"must be > 0, got {self.speed}")
        check(self.observe in ("camera", "sim"), "observe", f"must be 'camera' or 'sim', got '{self.observe}'")
        check(self.reanchor_after >= 0, "reanchor_after", f"must be >= 0, got {self.reanchor_after}")
        check(self.grasp_attempts >= 1, "grasp_attempts", f"must be >= 1, got {self.grasp_attempts}")


def step_towards(rec: Recorder, handle: RobotHandle, T_ee: np.ndarray, T_ee_next: np.ndarray, speed: float,
                 max_jump: float = 1.0) -> bool:
    """Move the hand to ``T_ee_next``: a straight Cartesian line if IK allows, else a joint-space move on
    the same IK branch; where neither reaches, as far along the step as they do (half, then a quarter:
    the loop re-observes and asks the policy again). False when not even a quarter step is possible."""
    for frac in (1.0, 0.5, 0.25):
        T_goal = se3.interpolate(T_ee, T_ee_next, frac)
        duration = max(0.3, se3.distance(T_ee, T_goal)[0] / speed)
        if motion.move_ee_linear(rec.step, handle, T_ee, T_goal, duration=duration, n_waypoints=4,
                                 settle_timeout=0.3):
            return True
        q = handle.ik(T_goal, handle.q())
        if q is not None and np.abs(q - handle.q()).max() < max_jump:  # never a swing of the whole arm
            motion.move_to(rec.step, handle, q, duration=duration, settle_timeout=0.3)
            return True
    return False


def agrees(expected: np.ndarray, T: np.ndarray, surface: np.ndarray | None, tol: float = 0.02) -> bool:
    """The object seen at ``T`` is where the hand says it is (``expected``). Judged on its surface: its
    centre and its ADD-S, so a tracker's flip between turns of a near-round object that look alike is
    not a disagreement; without a surface, on the position and a turn of under 45 deg."""
    if surface is not None:
        centre = surface.mean(axis=0)
        shift = np.linalg.norm(se3.apply(expected, centre[None]) - se3.apply(T, centre[None]))
        return shift < tol and symmetry.surface_distance(expected, T, surface) < tol
    dt, dr = se3.distance(T, expected)
    return dt < tol and np.degrees(dr) < 45.0


@dataclass
class Held:
    """The grasped object in the hand. The grasp measured when the fingers closed (``T_ee_obj``) and
    the arm's forward kinematics say where the object should be; the camera's pose is taken where it
    agrees with that (it sees a shift within the tolerance), the hand's where it does not, so a
    tracker that drifts while the fingers and the scene occlude the object neither steers the policy
    nor ends the episode. Seen elsewhere on ``reanchor_after`` observations in a row, the object has
    turned or shifted in the fingers, and the grasp is measured again from the seen pose (0: never).
    It has slipped out when the fingers close past it or lose contact with it (what the gripper itself
    senses)."""

    T_ee_obj: np.ndarray
    width: float  # the grasp's planned opening (m)
    body: int
    reanchor_after: int
    off: int = 0  # observations in a row that disagree with the hand
    reanchored: int = 0
    unseen: int = 0  # observations the tracker lost
    disagreed: int = 0
    attempts: int = 1  # grasps tried until this one held

    def dropped(self, handle: RobotHandle) -> bool:
        return handle.gripper_opening() < 0.3 * self.width or not handle.touching(self.body)

    def pose(self, handle: RobotHandle, seen: TruthObserver, tol: float = 0.02) -> np.ndarray:
        """Where the held object is now (world)."""
        expected = handle.ee_pose() @ self.T_ee_obj
        try:
            T = seen.pose("grasp", guess=expected)
        except TrackLost:  # the hand still has it
            self.unseen += 1
            return expected
        if agrees(expected, T, getattr(seen, "surface", None), tol):
            self.off = 0
            return T
        self.off, self.disagreed = self.off + 1, self.disagreed + 1
        if self.reanchor_after and self.off >= self.reanchor_after:
            self.T_ee_obj = se3.inv(handle.ee_pose()) @ T
            self.off, self.reanchored = 0, self.reanchored + 1
            return T
        return expected

    def stats(self) -> dict[str, float]:
        return {"reanchored": float(self.reanchored), "unseen_steps": float(self.unseen),
                "disagreed_steps": float(self.disagreed), "grasp_attempts": float(self.attempts)}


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
        held, failed, g, T_world_obj = attempt_grasp(world, seen, handle, policy, grasp, meshes, prompts, rec, lim,
                                                     policy_seed, missed, T_world_obj)
        if held is not None or failed.cause != "grasp_failed" or g is None or attempt == lim.grasp_attempts:
            break
        missed.append(g.T_obj_ee)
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
    """One approach and grasp: ``(Held, None, grasp, pose)`` when held, ``(None, Episode, grasp, pose)``
    when the fingers closed on nothing, ``(None, Episode, None, pose)`` for any other failure."""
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
    plan = plan_open_loop(policy, rel0, lim.progress_done, lim.max_steps)
    policy.reset(policy_seed)  # the closed loop starts afresh: the first step repeats the plan's first
    final_world = np.stack([T_world_target @ T for T in plan[-5:]])
    grasps = unlike(grasp.propose(meshes[prompts.grasp], T_world_obj, meshes[prompts.target], T_world_target,
                                  final_world, handle.gripper), missed)
    if not grasps:
        return None, Episode(False, "grasp_failed", 0, {"grasps": 0.0}), None, T_world_obj
    path_world = np.stack([T_world_target @ T for T in plan])
    grasp_body = world.body_id("grasp")
    chosen = choose_grasp(handle, grasps, T_world_obj, path_world,
                          avoid=lambda q: handle.arm_collides(q, [grasp_body]))
    if chosen is None:
        return None, Episode(False, "ik_unreachable", 0, {"grasps": float(len(grasps))}), None, T_world_obj
    g, q_pre, _ = chosen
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
    return Held(se3.inv(handle.ee_pose()) @ T_world_obj, g.width, grasp_body, lim.reanchor_after), None, g, T_world_obj


def manipulate(seen: TruthObserver, handle: RobotHandle, policy: PolicyRunner, held: Held, rec: Recorder,
               lim: Limits) -> tuple[int, Episode | None]:
    """Closed loop, receding horizon; ``(steps, None)`` when the policy says done, else a failed Episode."""
    T_world_target = seen.pose("target")
    rec.phase = "policy"
    steps, progress = 0, 0.0
    for steps in range(1, lim.max_steps + 1):
        T_world_obj = held.pose(handle, seen)
        rel = se3.inv(T_world_target) @ T_world_obj
        pred, progress = policy.predict(rel)
        rec.progress = progress
        if progress > lim.progress_done and still_predicted(rel, pred):
            return steps, None
        T_world_obj_next = T_world_target @ pred[0]
        T_ee = handle.ee_pose()
        T_ee_next = T_world_obj_next @ se3.inv(T_world_obj) @ T_ee  # the object's SE(3) change, on the hand
        if not step_towards(rec, handle, T_ee, T_ee_next, lim.speed):
            return steps, Episode(False, "ik_unreachable", steps, {"progress": progress})
        if held.dropped(handle):
            return steps, Episode(False, "slip", steps, {"progress": progress})
    return steps, Episode(False, "timeout", steps, {"progress": progress})


def retract(world, handle: RobotHandle, task: dict, T_world_start: np.ndarray, T_ee_obj: np.ndarray,
            rec: Recorder, lim: Limits) -> None:
    rec.phase = "retract"
    for _ in range(int(task["dwell"] / world.model.opt.timestep)):  # let the water run out
        rec.step()
    if task["release"] == "return":  # carry the object back to where it started
        T_up = se3.trans(z=0.15) @ handle.ee_pose()
        motion.move_ee_linear(rec.step, handle, handle.ee_pose(), T_up, duration=1.0)
        motion.move_ee_linear(rec.step, handle, T_up, T_world_start @ se3.inv(T_ee_obj), duration=2.0)
    motion.actuate_gripper(rec.step, handle, close=False, duration=0.5)
    T_ee = handle.ee_pose()
    motion.move_ee_linear(rec.step, handle, T_ee, T_ee @ se3.trans(z=-PREGRASP), duration=0.8, n_waypoints=5,
                          settle_timeout=0.2)
    motion.move_to(rec.step, handle, handle.home_q, duration=1.0, settle_timeout=0.3)
    for _ in range(int(lim.settle_seconds / world.model.opt.timestep)):
        rec.step()


def run_episode(world, handle: RobotHandle, policy: PolicyRunner, grasp: GraspPlugin, meshes: dict[str, Mesh],
                prompts: Prompts, T_world_start: np.ndarray, task: dict, rec: Recorder, lim: Limits,
                policy_seed: int, observer=None) -> Episode:
    """One episode; the policy is reset with ``policy_seed`` before the plan and again before the loop.
    ``observer(world)`` makes the episode's observer (default: the simulator's truth)."""
    policy.reset(policy_seed)
    mujoco.mj_resetData(world.model, world.data)
    handle.reset()
    world.set_pose("grasp", T_world_start)
    world.fill_particles()
    world.settle(0.3)
    seen = observer(world) if observer is not None else TruthObserver(world, meshes, prompts)
    try:
        T_world_start_seen = seen.pose("grasp")
        held, failed = approach_and_grasp(world, seen, handle, policy, grasp, meshes, prompts, rec, lim,
                                          policy_seed)
        if failed:
            return with_track_error(failed, seen)
        steps, failed = manipulate(seen, handle, policy, held, rec, lim)
        if failed:
            failed.final_error.update(held.stats())
            return with_track_error(failed, seen)
    except TrackLost as e:
        log.info("track lost: %s", e)
        return with_track_error(Episode(False, "track_lost", 0, {}), seen)
    retract(world, handle, task, T_world_start_seen, held.T_ee_obj, rec, lim)
    ok, err = success(task, world)
    return with_track_error(Episode(ok, "" if ok else "predicate_missed", steps, {**err, **held.stats()}), seen)


def with_track_error(ep: Episode, seen) -> Episode:
    """The episode with the observer's mean position error (m) against the truth, where it has one."""
    if getattr(seen, "errors", None):
        ep.final_error["track_err_m"] = float(np.mean(seen.errors))
    return ep
