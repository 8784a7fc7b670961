"""Planning for the evaluation loop: what the policy would do open loop, IK chained along a path, and
the choice of a grasp the arm can take and carry through (the seed's Section 3.5, approach and grasp)."""
from __future__ import annotations

import numpy as np

from registry import se3
from registry.contracts import PolicyRunner, RobotHandle

PREGRASP = 0.10  # metres back along the approach before the straight approach


def still_predicted(rel: np.ndarray, pred: np.ndarray, tol_m: float = 0.01, tol_deg: float = 3.0) -> bool:
    """The policy's next pose is where the object already is: with the progress past the threshold, the
    task is done. (The progress head is only as fine as one keyframe: near the end of a long final motion,
    such as a slide into a slot, it can pass the threshold one keyframe early, a few cm short.)"""
    dt, dr = se3.distance(rel, pred[0])
    return dt < tol_m and np.degrees(dr) < tol_deg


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


def reachable_along(handle: RobotHandle, q0: np.ndarray, poses, pass_over: int = 0, max_jump: float = 1.0,
                    step_m: float = 0.03, step_rad: float = 0.25) -> tuple[np.ndarray, int] | None:
    """IK chained through end-effector ``poses`` from ``q0`` (long steps subdivided, as the hand moves
    along them): ``(last solution, poses passed over)``, or None when a pose is out of reach or needs a
    jump to another IK branch (a flip of the wrist mid-task). Up to ``pass_over`` poses in a row may be
    passed over, the hand going straight to the next one, as the closed loop steps to a later predicted
    pose when the next is out of reach; the last pose never is."""
    q, T_prev, run, passed = q0, handle.fk(q0), 0, 0
    for j, T in enumerate(poses):
        q_next = chain_ik(handle, q, T_prev, T, max_jump, step_m, step_rad)
        if q_next is None:
            if run == pass_over or j == len(poses) - 1:
                return None
            run, passed = run + 1, passed + 1
            continue
        q, T_prev, run = q_next, T, 0
    return q, passed


def chain_ik(handle: RobotHandle, q: np.ndarray, T_from: np.ndarray, T_to: np.ndarray, max_jump: float,
             step_m: float, step_rad: float) -> np.ndarray | None:
    """IK along the straight line from ``T_from`` (reached at ``q``) to ``T_to``, each solution seeded by
    the one before, without restarts (``local``); None on a miss or a jump of any joint over ``max_jump``.
    (With restarts, on hang/panda's episodes 0-1, the restarts after 1372 failed seeded steps jumped in
    83-90% of them and rescued 7, in 44-55% of the grasp choice's time.)"""
    dt, dr = se3.distance(T_from, T_to)
    n = int(np.ceil(max(dt / step_m, dr / step_rad, 1.0)))
    for Tk in (se3.interpolate(T_from, T_to, (k + 1) / n) for k in range(n)):
        q_next = handle.ik(Tk, q, local=True)
        if q_next is None or np.abs(q_next - q).max() > max_jump:
            return None
        q = q_next
    return q


def grasp_branches(handle: RobotHandle, T_ee: np.ndarray, extra_seeds: int) -> list[np.ndarray]:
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


def choose_grasp(handle: RobotHandle, grasps, T_world_obj, path_world, avoid, max_tries: int = 64,
                 near_home: float = 1.6, branch_tries: int = 64, extra_seeds: int = 10, score_tie: float = 0.1,
                 pass_over: int = 0):
    """The best-scored grasp whose pre-grasp, grasp and final end-effector poses the arm reaches and can
    follow the path between without touching anything at them (``avoid(q)``), preferring a configuration
    near home (a far IK branch means a long swing of the whole arm): among the carriable grasps scored
    within ``score_tie`` of the best carriable one, the first reached near home, else the one nearest
    home. A grasp scored lower is not taken for being nearer home: on the panda, place's best grasps
    (across the mug, 6.6 cm) were carriable only on a far branch, and the near-home rule went down the
    list to a 1.4 cm pinch of the wall, which a centimetre of tracking error misses (9 of 20 episodes).
    The best ``branch_tries`` grasps are also tried on ``extra_seeds`` other IK branches: the branch IK
    finds from home can sit at a joint limit, from where the arm cannot follow the path.
    Only when no grasp carries the object along the whole path, the one that does passing over the
    fewest poses (up to ``pass_over`` in a row; best-scored first): stack's plan on the ur5 arcs the
    bowl out past the arm's reach for a pose or two, which the closed loop can step over.
    Returns ``(grasp, q_pregrasp, q_grasp)`` or None."""
    fallback, top, detour = None, None, None
    for i, g in enumerate(grasps[:max_tries]):
        if top is not None and g.score < top - score_tie:
            break
        T_ee = T_world_obj @ g.T_obj_ee
        for q_grasp in grasp_branches(handle, T_ee, extra_seeds if i < branch_tries else 0):
            q_pre = handle.ik(T_ee @ se3.trans(z=-PREGRASP), q_grasp)
            if q_pre is None:
                continue
            if avoid(q_pre) or avoid(q_grasp):  # before the carry, which costs most of the time
                continue
            carried = reachable_along(handle, q_grasp, [T @ g.T_obj_ee for T in path_world],
                                      pass_over if top is None else 0)
            if carried is None or avoid(carried[0]):
                continue
            if carried[1]:
                if detour is None or carried[1] < detour[0]:
                    detour = (carried[1], (g, q_pre, q_grasp))
                continue
            top = g.score if top is None else top
            reach = float(np.abs(q_pre - handle.home_q).max())
            if reach < near_home:
                return g, q_pre, q_grasp
            if fallback is None or reach < fallback[0]:
                fallback = (reach, (g, q_pre, q_grasp))
    if fallback:
        return fallback[1]
    return detour[1] if detour else None
