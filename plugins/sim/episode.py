"""One evaluation episode in the MuJoCo world, the seed's three stages on any robot (Section 3.5):

    approach and grasp : grasp proposals on the object's mesh, filtered by the sphere check at the
                         open-loop plan's last pose and the 4 before it; pre-grasp, straight approach, close
                         (``plugins/sim/grasping.py``)
    object manipulation: the held object's pose relative to the target's first pose, predict 4 poses,
                         execute the first (its SE(3) change mapped onto the end effector, IK; out of
                         reach, a later one), re-observe; until the predicted progress exceeds
                         ``progress_done``. Held, the object's pose is the hand's times the grasp,
                         re-measured when the camera sees it has moved in the fingers
                         (``plugins/sim/holding.py``)
    retract and reset  : release (or return the object), back off along the approach, or out the way
                         the hand came in where the target is in the way (``back_out``), go home,
                         settle; then the task's physical success predicate on the simulator state, which
                         fails a target knocked over (the rollout's target is a free body)

Only the robot's handle is robot-specific; it is used through its contract alone.
Object poses come from an observer (``plugins/sim/observe.py``: the camera with the configured segmenter
and tracker, or the simulator's truth), in the frames of the meshes the pipeline built (a reconstructed
mesh has its own frame). When the tracker loses the object before the grasp, the episode fails with
``track_lost``; held, the hand still knows where it is.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np

from plugins.robot import motion
from plugins.sim.grasping import approach_and_grasp
from plugins.sim.holding import Held
from plugins.sim.planning import PREGRASP, still_predicted
from plugins.sim.recorder import Recorder
from plugins.sim.observe import TrackLost, TruthObserver
from plugins.sim.success import knocked_over, success, target_moved
from registry import se3
from registry.artifacts import Episode, Mesh, Prompts
from registry.contracts import GraspPlugin, PolicyRunner, RobotHandle
from registry.options import check

log = logging.getLogger("marionette.eval")
RELEASE_CLEARANCE = 0.03  # m the open hand keeps above the object it let go, on its way out


@dataclass(frozen=True)
class Limits:
    """How an episode runs (the options of ``evaluator=sim``)."""

    max_steps: int = 40  # policy steps before an episode times out
    progress_done: float = 0.9  # the move phase ends once the predicted progress exceeds this (and the policy holds still)
    settle_seconds: float = 1.0  # after the retract, before the success predicate
    speed: float = 0.12  # m/s of the end effector while following the policy
    observe: str = "camera"  # camera: the segmenter and an online tracker on the camera; sim: the simulator's poses
    reanchor_after: int = 3  # held: the grasp is measured again once seen elsewhere this many steps in a row (0: never)
    grasp_attempts: int = 3  # fingers closed on nothing: back off and grasp again, this many tries in all
    pass_over: int = 3  # out of reach, the hand may go to a later pose of the horizon, this many passed over
    resample: int = 2  # no pose of the horizon in reach: the policy is asked again (new noise), this many times

    def __post_init__(self):
        check(self.max_steps >= 1, "max_steps", f"must be >= 1, got {self.max_steps}")
        check(0.0 < self.progress_done <= 1.0, "progress_done", f"must be in (0, 1], got {self.progress_done}")
        check(self.settle_seconds >= 0.0, "settle_seconds", f"must be >= 0, got {self.settle_seconds}")
        check(self.speed > 0.0, "speed", f"must be > 0, got {self.speed}")
        check(self.observe in ("camera", "sim"), "observe", f"must be 'camera' or 'sim', got '{self.observe}'")
        check(self.reanchor_after >= 0, "reanchor_after", f"must be >= 0, got {self.reanchor_after}")
        check(self.pass_over >= 0, "pass_over", f"must be >= 0, got {self.pass_over}")
        check(self.grasp_attempts >= 1, "grasp_attempts", f"must be >= 1, got {self.grasp_attempts}")
        check(self.resample >= 0, "resample", f"must be >= 0, got {self.resample}")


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


def step_to_predicted(rec: Recorder, handle: RobotHandle, T_world_target: np.ndarray, T_world_obj: np.ndarray,
                      pred: np.ndarray, lim: Limits) -> bool:
    """Carry the object towards the first predicted pose, or, out of reach, a later one of the horizon (up
    to ``lim.pass_over`` passed over: a plan that arcs past the arm's reach comes back into it)."""
    T_ee = handle.ee_pose()
    for T_rel in pred[:lim.pass_over + 1]:
        T_ee_next = T_world_target @ T_rel @ se3.inv(T_world_obj) @ T_ee  # the object's SE(3) change, on the hand
        if step_towards(rec, handle, T_ee, T_ee_next, lim.speed):
            return True
    return False


def step_or_resample(rec: Recorder, handle: RobotHandle, policy: PolicyRunner, rel: np.ndarray,
                     T_world_target: np.ndarray, T_world_obj: np.ndarray, pred: np.ndarray, lim: Limits) -> bool:
    """``step_to_predicted``; where no pose of the horizon is in reach, the policy samples another horizon
    from the same observation (a diffusion policy's samples differ with their noise: one may stay within
    the arm's reach), up to ``lim.resample`` times."""
    for attempt in range(lim.resample + 1):
        if attempt:
            pred, _ = policy.predict(rel)
        if step_to_predicted(rec, handle, T_world_target, T_world_obj, pred, lim):
            if attempt:
                log.info("out of reach: the policy's sample %d of the step reached", attempt + 1)
            return True
    return False


def manipulate(seen: TruthObserver, handle: RobotHandle, policy: PolicyRunner, held: Held, rec: Recorder,
               lim: Limits, path: list[np.ndarray] | None = None) -> tuple[int, Episode | None]:
    """Closed loop, receding horizon; ``(steps, None)`` when the policy says done, else a failed Episode.
    ``path`` collects the hand's pose before each step (the way back out, for the retract)."""
    T_world_target = seen.pose("target")
    rec.phase = "policy"
    steps, progress = 0, 0.0
    path = [] if path is None else path
    for steps in range(1, lim.max_steps + 1):
        path.append(handle.ee_pose())
        T_world_obj = held.pose(handle, seen)
        rel = se3.inv(T_world_target) @ T_world_obj
        pred, progress = policy.predict(rel)
        rec.progress = progress
        if progress > lim.progress_done and still_predicted(rel, pred):
            return steps, None
        if not step_or_resample(rec, handle, policy, rel, T_world_target, T_world_obj, pred, lim):
            return steps, Episode(False, "ik_unreachable", steps, {"progress": progress})
        if held.dropped(handle):
            return steps, Episode(False, "slip", steps, {"progress": progress})
    return steps, Episode(False, "timeout", steps, {"progress": progress})


def back_out(handle: RobotHandle, path: list[np.ndarray], collides: Callable[[np.ndarray], bool],
             floor: float = -np.inf) -> np.ndarray | None:
    """Joint waypoints taking the opened hand out of the target's way: back along its approach as far as
    the arm stays clear of the target (PREGRASP at most); where that stops short (under a coffee machine's
    top the hand meets it), out the way it came in, at the height it reached (the policy phase's hand path
    backwards, each pose lifted to that height: lower, the open fingers drag the object along), until the
    rest of the way back along the approach and the move home from there are clear. Never below ``floor``
    (the top of the object just let go, and a margin) where the path was above it: a pose of the path
    that the arm reaches clear only lower is passed over (the collision check leaves the fingers out, so
    the hand lowered under the machine's top onto the mug it had just set down and knocked it over).
    None: no waypoint."""
    q, T_ee = handle.q(), handle.ee_pose()
    qs, q, backed = _along_approach(handle, T_ee, q, PREGRASP, collides)
    if backed >= PREGRASP - 1e-9 and _clear_way(q, handle.home_q, collides):
        return np.array(qs)
    reached = float(handle.fk(q)[2, 3])
    for T in reversed(path):
        q_next, T_at = _lifted_clear(handle, T, reached, q, collides, floor)
        if q_next is None:
            if T[2, 3] < floor:
                continue  # not clear above the object let go: a pose further back may be
            break
        qs.append(q_next)
        q = q_next
        up, q_up, d = _along_approach(handle, T_at, q, PREGRASP, collides, step=0.02)
        if d >= PREGRASP - 1e-9 and _clear_way(q_up, handle.home_q, collides):
            return np.array(qs + up)
    return np.array(qs) if qs else None


def _clear_way(q0: np.ndarray, q1: np.ndarray, collides: Callable[[np.ndarray], bool], n: int = 8) -> bool:
    """Whether the joint-space line from ``q0`` to ``q1`` (the move home) is clear at ``n`` points."""
    return not any(collides(q0 + s * (q1 - q0)) for s in np.linspace(0.0, 1.0, n + 1)[1:])


def _lifted_clear(handle: RobotHandle, T: np.ndarray, height: float, q: np.ndarray,
                  collides: Callable[[np.ndarray], bool], floor: float = -np.inf, step: float = 0.01):
    """``(q, pose)``: pose ``T`` of the hand's path lifted as near ``height`` as the arm is clear (a step
    below it first: the height was the last clear one where the hand rose, over other ground), not below
    ``floor``; else at its own height unchecked, where the hand has already been, if that is not below
    ``floor``; ``(None, None)`` when unreachable or only below ``floor``."""
    for z in np.arange(height - step, max(T[2, 3], floor) - 1e-9, -step):
        T_at = np.array(T, dtype=float, copy=True)
        T_at[2, 3] = z
        q_at = handle.ik(T_at, q, local=True)
        if q_at is not None and not collides(q_at):
            return q_at, T_at
    if T[2, 3] < floor:
        return None, None
    q_at = handle.ik(T, q, local=True)
    return (q_at, np.asarray(T, float)) if q_at is not None else (None, None)


def _along_approach(handle: RobotHandle, T_ee: np.ndarray, q: np.ndarray, distance: float,
                    collides: Callable[[np.ndarray], bool], step: float = 0.01):
    """``(waypoints, last q, distance reached)`` backing the hand from ``T_ee`` along its approach in
    ``step``s, up to ``distance``, as long as each waypoint is reachable and clear."""
    qs, reached = [], 0.0
    for d in np.arange(step, distance + 1e-9, step):
        q_next = handle.ik(T_ee @ se3.trans(z=-d), q, local=True)
        if q_next is None or collides(q_next):
            break
        qs.append(q_next)
        q, reached = q_next, float(d)
    return qs, q, reached


def retract(world, handle: RobotHandle, task: dict, T_world_start: np.ndarray, T_ee_obj: np.ndarray,
            rec: Recorder, lim: Limits, path: list[np.ndarray] = (),
            collides: Callable[[np.ndarray], bool] = lambda q: False, floor: float = -np.inf) -> None:
    """Release (or return the object), back out (``back_out``, not below ``floor``), go home, settle."""
    rec.phase = "retract"
    for _ in range(int(task["dwell"] / world.model.opt.timestep)):  # let the water run out
        rec.step()
    if task["release"] == "return":  # carry the object back to where it started
        T_up = se3.trans(z=0.15) @ handle.ee_pose()
        motion.move_ee_linear(rec.step, handle, handle.ee_pose(), T_up, duration=1.0)
        motion.move_ee_linear(rec.step, handle, T_up, T_world_start @ se3.inv(T_ee_obj), duration=2.0)
    motion.actuate_gripper(rec.step, handle, close=False, duration=0.5)
    out = back_out(handle, list(path) if task["release"] == "open" else [], collides, floor)
    if out is not None:
        motion.follow(rec.step, handle, out, duration=max(0.8, 0.4 * len(out)), settle_timeout=0.2)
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
            return finished(failed, seen, world, task)
        path: list[np.ndarray] = []
        steps, failed = manipulate(seen, handle, policy, held, rec, lim, path)
        if failed:
            failed.final_error.update(held.stats())
            return finished(failed, seen, world, task)
    except TrackLost as e:
        log.info("track lost: %s", e)
        return finished(Episode(False, "track_lost", 0, {}), seen, world, task)
    seen_target = [(meshes[prompts.target], seen.pose("target"))]  # what the arm keeps clear of
    ignore = [world.body_id("grasp"), world.body_id("target")]
    let_go = handle.ee_pose() @ held.T_ee_now()  # where the hand last had the object (the camera's, agreeing)
    top = float(se3.apply(let_go, np.asarray(meshes[prompts.grasp].vertices, float))[:, 2].max())
    retract(world, handle, task, T_world_start_seen, held.T_ee_obj, rec, lim, path,
            lambda q: handle.arm_collides(q, ignore, seen_target), top + RELEASE_CLEARANCE)
    ok, err = success(task, world)
    cause = "" if ok else "target_knocked" if knocked_over(err) else "predicate_missed"
    return finished(Episode(ok, cause, steps, {**err, **held.stats()}), seen, world, task)


def finished(ep: Episode, seen, world, task: dict) -> Episode:
    """The episode with the observer's mean position error (m) against the truth, where it has one, and
    how far the target was moved (also when the episode failed before the predicate)."""
    ep.final_error.update(target_moved(task, world))
    if getattr(seen, "errors", None):
        ep.final_error["track_err_m"] = float(np.mean(seen.errors))
    return ep
