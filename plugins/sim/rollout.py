"""Closed-loop evaluation in the MuJoCo world: the seed's three stages on any robot (Section 3.5).

    approach and grasp : grasp proposals on the object's mesh, filtered by the sphere check at the
                         planned 95%-progress pose and the 4 before it; pre-grasp, straight approach, close
    object manipulation: observe the object's pose relative to the target's first pose, predict 4 poses,
                         execute the first (its SE(3) change mapped onto the end effector, IK), re-observe;
                         until the predicted progress exceeds ``progress_done``
    retract and reset  : release (or return the object), back off along the approach, go home, settle;
                         then the task's physical success predicate on the simulator state

Only the grasp offsets and the IK are robot-specific (the ``RobotHandle``); everything here is shared.
The observer reads the object poses from the simulator (a pose tracker that never loses the object).
"""
from __future__ import annotations

import logging

import cv2
import numpy as np
from tqdm import tqdm

from plugins.robot import motion
from plugins.sim.world import SimWorld, sample_scenes, success
from registry import se3
from registry.artifacts import Episode, EvalResult, Mesh, Prompts
from registry.contracts import GraspPlugin, PolicyRunner, RobotPlugin

log = logging.getLogger("marionette.eval")

PREGRASP = 0.10  # metres back along the approach before the straight approach
SPEED = 0.12  # m/s of the end effector while following the policy
VIDEO_EVERY = 20  # physics steps per recorded frame (25 fps at 2 ms)


class Recorder:
    """Steps the world and keeps every VIDEO_EVERY-th frame, with the predicted progress drawn on it."""

    def __init__(self, world: SimWorld, record: bool, scale: float = 0.5):
        self.world, self.record, self.scale = world, record, scale
        self.frames: list[np.ndarray] = []
        self.progress = 0.0
        self.phase = ""
        self._n = 0

    def step(self) -> None:
        self.world.step()
        self._n += 1
        if self.record and self._n % VIDEO_EVERY == 0:
            self.frames.append(self._frame())

    def _frame(self) -> np.ndarray:
        img = self.world.render_rgb()
        img = cv2.resize(img, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        w = img.shape[1]
        cv2.rectangle(img, (8, 8), (8 + int((w // 3) * self.progress), 20), (60, 200, 60), -1)
        cv2.rectangle(img, (8, 8), (8 + w // 3, 20), (220, 220, 220), 1)
        cv2.putText(img, f"{self.phase} {self.progress:.0%}", (12, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (230, 230, 230), 1, cv2.LINE_AA)
        return img


def plan_open_loop(policy: PolicyRunner, rel0: np.ndarray, done: float, max_steps: int) -> list[np.ndarray]:
    """The poses the policy would visit from ``rel0`` if every step were executed exactly."""
    poses, rel = [rel0], rel0
    for _ in range(max_steps):
        pred, progress = policy.predict(rel)
        if progress > done and still_predicted(rel, pred):
            break
        rel = pred[0]
        poses.append(rel)
    return poses


def arm_hits_target(world: SimWorld, handle, q: np.ndarray) -> bool:
    """Whether the arm at ``q`` would touch the target or the table (checked on the robot's own model,
    as a motion planner would; the gripper spheres of the grasp filter do not cover the forearm)."""
    import mujoco

    m, d = world.model, world.data
    saved = d.qpos.copy()
    d.qpos[handle.qadr] = q
    mujoco.mj_forward(m, d)
    robot = set(np.nonzero(np.isin(m.body_rootid, [m.body_rootid[handle.root_body]]))[0])
    fingers = set(handle.finger_bodies)
    hit = False
    for c in d.contact[: d.ncon]:
        b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
        for a, b in ((b1, b2), (b2, b1)):
            if a in robot and a not in fingers and b not in robot and b != world.body_id("grasp") and c.dist < 0:
                hit = True
    d.qpos[:] = saved
    mujoco.mj_forward(m, d)
    return hit


def reachable_along(handle, q0: np.ndarray, poses, max_jump: float = 1.0, step_m: float = 0.03,
                    step_rad: float = 0.25) -> np.ndarray | None:
    """IK chained through end-effector ``poses`` from ``q0`` (long steps subdivided, as the hand moves
    along them); the last solution, or None when a pose is out of reach or needs a jump to another IK
    branch (a flip of the wrist mid-task)."""
    q = q0
    T_prev = handle.fk(q0)
    for T in poses:
        dt, dr = se3.distance(T_prev, T)
        n = int(np.ceil(max(dt / step_m, dr / step_rad, 1.0)))
        for Tk in (se3.interpolate(T_prev, T, (k + 1) / n) for k in range(n)):
            q_next = handle.ik(Tk, q)
            if q_next is None or np.abs(q_next - q).max() > max_jump:
                return None
            q = q_next
        T_prev = T
    return q


def grasp_branches(handle, T_ee: np.ndarray, extra_seeds: int) -> list[np.ndarray]:
    """Distinct IK solutions for a grasp pose: from home, then from fixed seeds around it (another elbow
    or wrist branch may clear the target or carry the object through where the first one cannot)."""
    sols: list[np.ndarray] = []
    for k in range(extra_seeds + 1):
        seed = handle.home_q if k == 0 else handle.home_q + np.random.default_rng(k).uniform(-1.0, 1.0,
                                                                                             len(handle.home_q))
        q = handle.ik(T_ee, seed)
        if q is not None and all(np.abs(q - s).max() > 0.3 for s in sols):
            sols.append(q)
    return sols


def choose_grasp(world: SimWorld, handle, grasps, T_world_obj, final_world, max_tries: int = 64,
                 near_home: float = 1.6, path_world=None, branch_tries: int = 16, extra_seeds: int = 3):
    """The best-scored grasp whose pre-grasp, grasp and final end-effector poses the arm reaches in a
    configuration near home (a far IK branch means a long, slow swing of the whole arm) without the arm
    touching the target at the end; failing that, the reachable one nearest home. The best
    ``branch_tries`` grasps are also tried on ``extra_seeds`` other IK branches."""
    fallback = None
    path = path_world if path_world is not None else final_world
    for i, g in enumerate(grasps[:max_tries]):
        T_ee = T_world_obj @ g.T_obj_ee
        for q_grasp in grasp_branches(handle, T_ee, extra_seeds if i < branch_tries else 0):
            q_pre = handle.ik(T_ee @ se3.trans(z=-PREGRASP), q_grasp)
            if q_pre is None:
                continue
            q_final = reachable_along(handle, q_grasp, [T @ g.T_obj_ee for T in path])
            if q_final is None or any(arm_hits_target(world, handle, q) for q in (q_pre, q_grasp, q_final)):
                continue
            reach = float(np.abs(q_pre - handle.home_q).max())
            if reach < near_home:
                return g, q_pre, q_grasp
            if fallback is None or reach < fallback[0]:
                fallback = (reach, (g, q_pre, q_grasp))
    return fallback[1] if fallback else None


def still_predicted(rel: np.ndarray, pred: np.ndarray, tol_m: float = 0.01, tol_deg: float = 3.0) -> bool:
    """The policy's next pose is where the object already is: with the progress past the threshold, the
    task is done. (The progress head is only as fine as one keyframe: near the end of a long final motion,
    such as a slide into a slot, it can pass the threshold one keyframe early, a few cm short.)"""
    dt, dr = se3.distance(rel, pred[0])
    return dt < tol_m and np.degrees(dr) < tol_deg


def step_towards(rec: Recorder, handle, T_ee: np.ndarray, T_ee_next: np.ndarray, max_jump: float = 1.0) -> bool:
    """Move the hand to ``T_ee_next``: a straight Cartesian line if IK allows, else a joint-space move on
    the same IK branch; where neither reaches, as far along the step as they do (half, then a quarter:
    the loop re-observes and asks the policy again). False when not even a quarter step is possible."""
    for frac in (1.0, 0.5, 0.25):
        T_goal = se3.interpolate(T_ee, T_ee_next, frac)
        duration = max(0.3, se3.distance(T_ee, T_goal)[0] / SPEED)
        if motion.move_ee_linear(rec.step, handle, T_ee, T_goal, duration=duration, n_waypoints=4,
                                 settle_timeout=0.3):
            return True
        q = handle.ik(T_goal, handle.q())
        if q is not None and np.abs(q - handle.q()).max() < max_jump:  # never a swing of the whole arm
            motion.move_to(rec.step, handle, q, duration=duration, settle_timeout=0.3)
            return True
    return False


def holding(handle, world: SimWorld, T_ee_obj: np.ndarray, tol: float = 0.02) -> bool:
    """The object is still where the grasp put it in the hand (no slip, not dropped)."""
    T = se3.inv(handle.ee_pose()) @ world.pose("grasp")
    dt, dr = se3.distance(T, T_ee_obj)
    return dt < tol and np.degrees(dr) < 20.0


def run_episode(world: SimWorld, handle, policy: PolicyRunner, grasp: GraspPlugin, meshes: dict[str, Mesh],
                prompts: Prompts, T_world_start: np.ndarray, task: dict, rec: Recorder,
                max_steps: int, progress_done: float, settle_seconds: float) -> Episode:
    import mujoco

    mujoco.mj_resetData(world.model, world.data)
    handle.reset()
    world.set_pose("grasp", T_world_start)
    world.fill_particles()
    world.settle(0.3)

    # -- approach and grasp --------------------------------------------------------------------------
    T_world_target = world.pose("target")  # observed once: the target stays still
    rel0 = se3.inv(T_world_target) @ world.pose("grasp")
    plan = plan_open_loop(policy, rel0, progress_done, max_steps)
    final_world = np.stack([T_world_target @ T for T in plan[-5:]])
    grasps = grasp.propose(meshes[prompts.grasp], world.pose("grasp"), meshes[prompts.target], T_world_target,
                           final_world, handle.gripper)
    if not grasps:
        return Episode(False, "grasp_failed", 0, {"grasps": 0.0})
    path_world = np.stack([T_world_target @ T for T in plan])
    chosen = choose_grasp(world, handle, grasps, world.pose("grasp"), final_world, path_world=path_world)
    if chosen is None:
        return Episode(False, "ik_unreachable", 0, {"grasps": float(len(grasps))})
    g, q_pre, q_grasp = chosen
    rec.phase = "approach"
    motion.move_to(rec.step, handle, q_pre, duration=1.0, settle_timeout=0.5)
    T_grasp = world.pose("grasp") @ g.T_obj_ee
    if not motion.move_ee_linear(rec.step, handle, handle.ee_pose(), T_grasp, duration=1.0, n_waypoints=8,
                                 settle_timeout=0.5):
        return Episode(False, "ik_unreachable", 0)
    rec.phase = "grasp"
    motion.actuate_gripper(rec.step, handle, close=True, duration=0.6)
    if handle.gripper_opening() < 0.3 * g.width or not handle.touching(world.body_id("grasp")):
        return Episode(False, "grasp_failed", 0, {"opening": handle.gripper_opening()})
    T_ee_obj = se3.inv(handle.ee_pose()) @ world.pose("grasp")

    # -- object manipulation: closed loop, receding horizon ------------------------------------------
    rec.phase = "policy"
    steps, progress = 0, 0.0
    for steps in range(1, max_steps + 1):
        T_world_obj = world.pose("grasp")
        rel = se3.inv(T_world_target) @ T_world_obj
        pred, progress = policy.predict(rel)
        rec.progress = progress
        if progress > progress_done and still_predicted(rel, pred):
            break
        T_world_obj_next = T_world_target @ pred[0]
        T_ee = handle.ee_pose()
        T_ee_next = T_world_obj_next @ se3.inv(T_world_obj) @ T_ee  # the object's SE(3) change, on the hand
        if not step_towards(rec, handle, T_ee, T_ee_next):
            return Episode(False, "ik_unreachable", steps, {"progress": progress})
        if not holding(handle, world, T_ee_obj):
            return Episode(False, "slip", steps, {"progress": progress})
    else:
        return Episode(False, "timeout", steps, {"progress": progress})

    # -- retract and reset ---------------------------------------------------------------------------
    rec.phase = "retract"
    for _ in range(int(float(task.get("dwell", 0.0)) / world.model.opt.timestep)):  # let the water run out
        rec.step()
    if task.get("release", "open") == "return":  # carry the object back to where it started
        T_up = se3.trans(z=0.15) @ handle.ee_pose()
        motion.move_ee_linear(rec.step, handle, handle.ee_pose(), T_up, duration=1.0)
        motion.move_ee_linear(rec.step, handle, T_up, T_world_start @ se3.inv(T_ee_obj), duration=2.0)
    motion.actuate_gripper(rec.step, handle, close=False, duration=0.5)
    T_ee = handle.ee_pose()
    motion.move_ee_linear(rec.step, handle, T_ee, T_ee @ se3.trans(z=-PREGRASP), duration=0.8, n_waypoints=5,
                          settle_timeout=0.2)
    motion.move_to(rec.step, handle, handle.home_q, duration=1.0, settle_timeout=0.3)
    for _ in range(int(settle_seconds / world.model.opt.timestep)):
        rec.step()
    ok, err = success(task, world)
    return Episode(ok, "" if ok else "predicate_missed", steps, err)


def evaluate(task: dict, robot: RobotPlugin, policy: PolicyRunner, grasp: GraspPlugin, meshes: dict[str, Mesh],
             prompts: Prompts, episodes: int = 20, seed: int = 0, record_video: bool = True,
             max_steps: int = 40, progress_done: float = 0.95, settle_seconds: float = 1.0) -> EvalResult:
    """``episodes`` episodes from held-out initial scenes (never among the demo scenes)."""
    world = SimWorld(task, robot=robot, particles=True)
    handle = robot.bind(world.model, world.data)
    starts = sample_scenes(task, episodes + seed, held_out=True)[seed:]
    results, video = [], None
    bar = tqdm(starts, desc=f"evaluate {task['name']} on {robot.label}", unit="episode")
    for i, T0 in enumerate(bar):
        rec = Recorder(world, record=record_video and i == 0)
        ep = run_episode(world, handle, policy, grasp, meshes, prompts, T0, task, rec, max_steps,
                         progress_done, settle_seconds)
        results.append(ep)
        if rec.frames:
            video = np.stack(rec.frames)
        bar.set_postfix(success=f"{sum(e.success for e in results)}/{len(results)}")
        log.info("episode %d: %s%s", i, "success" if ep.success else "failure: ", ep.cause)
    world.close()
    return EvalResult(robot=robot.label, episodes=results, video=video)
