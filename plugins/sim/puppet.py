"""The string-puppet path: how the grasped object moves in a generated demonstration video.

Timing of one video (``n_frames`` at ``fps``; 81 at 16 fps = 5 s)::

    | attach (still, strings come down) | transport: one arch to `via` | final action | hold (still) |
    0                               t_attach                        t_via          t_end           T

* transport: in xy, the distance to ``via`` shrinks steadily while the bearing swings round to the
  target's open front (plus a small random bow), so the object arrives from the front; z = chord + an
  arch (a parabola in the path parameter) with its peak near the middle, clearance >= max(1.5 x object height, 0.25 m) above the table; a minimum-jerk
  time law, so the object starts and stops smoothly and never reverses; yaw turns from the start to
  the goal about one axis (slerp) over the transport.
* final action, from ``via`` to ``goal`` (both in the target frame), by ``final_action.type``:
  ``set_down``: xy first (done at 75 %), z eases down to the goal with zero end velocity (a gentle
  set-down; ``via`` above the goal); ``slide_in``: one straight line at the goal's orientation (``via`` in
  front of a slot or a rail's end); ``tilt``: a rotation by ``angle_deg`` about one ``axis`` through
  ``pivot`` (both in the object frame), ending at the goal; ``via`` is the goal tilted back.

Failures (``inject_failure``) are labelled in ``info``: jump (a teleport), stops_short,
wrong_final_pose, target_drift (the target moves), morph (the object changes colour or size on screen),
pass_through (the path goes through the target's body) and camera_moves (the view pans and tilts).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from plugins.robot.motion import min_jerk
from plugins.sim import objects
from plugins.sim.primitives import COLORS, rgba
from plugins.sim.task import goal_pose, load_task
from registry import se3

FAILURES = ("jump", "stops_short", "wrong_final_pose", "target_drift", "morph", "pass_through", "camera_moves")


def peak_clearance(task: dict) -> float:
    """The lowest allowed peak height of the object's bottom above the table."""
    return max(1.5 * objects.height(task["grasp"]), 0.25)


def _upright_yaw(R: np.ndarray) -> float:
    return float(np.arctan2(R[1, 0], R[0, 0]))


def puppet_path(T_world_start: np.ndarray, T_world_target: np.ndarray, task: dict, rng: np.random.Generator,
                n_frames: int = 81, fps: float = 16.0) -> tuple[np.ndarray, dict]:
    """Poses (n_frames x 4 x 4, world) of the grasped object along one randomised puppet path."""
    task = load_task(task, require_success=False)
    rng = rng if rng is not None else np.random.default_rng()
    T = (n_frames - 1) / fps
    times = np.arange(n_frames) / fps
    G_t = goal_pose(task)
    T_world_goal = T_world_target @ G_t
    via_t = via_pose(task)
    final = final_motion(task)
    T_world_via = T_world_target @ via_t

    # timing, varied per demo
    t_attach = rng.uniform(0.5, 0.75)
    t_hold = rng.uniform(0.35, 0.6)
    move = T - t_attach - t_hold
    t_via = t_attach + move * rng.uniform(0.6, 0.7)
    t_end = T - t_hold

    # transport geometry
    p0, p1 = T_world_start[:3, 3], T_world_via[:3, 3]
    # xy in polar coordinates about `via`: the distance shrinks linearly in the path parameter (so the
    # object never backs away), the bearing swings from the start's to the target's open front along
    # the shorter way (never over the target), straight in for the last 15 %, plus a random bow
    front = T_world_target[:3, 0]
    d0 = p0[:2] - p1[:2]
    r0 = float(np.linalg.norm(d0))
    th0 = float(np.arctan2(d0[1], d0[0]))
    th1 = float(np.arctan2(front[1], front[0]))
    dth = (th1 - th0 + np.pi) % (2 * np.pi) - np.pi
    bow = rng.uniform(-0.15, 0.15)
    peak = peak_clearance(task) * rng.uniform(1.05, 1.3)
    arch = peak - 0.5 * (p0[2] + p1[2])
    R0 = Rotation.from_matrix(T_world_start[:3, :3])
    R1 = Rotation.from_matrix(T_world_via[:3, :3])
    slerp = Slerp([0.0, 1.0], Rotation.concatenate([R0, R1]))

    poses = np.tile(np.eye(4), (n_frames, 1, 1))
    for k, t in enumerate(times):
        if t <= t_attach:
            poses[k] = T_world_start
        elif t <= t_via:
            s = float(min_jerk((t - t_attach) / (t_via - t_attach)))
            th = th0 + dth * float(min_jerk(s / 0.85)) + bow * np.sin(np.pi * s)
            xy = p1[:2] + r0 * (1 - s) * np.array([np.cos(th), np.sin(th)])
            z = (1 - s) * p0[2] + s * p1[2] + arch * 4 * s * (1 - s)
            poses[k] = se3.make(slerp([s])[0], [xy[0], xy[1], z])
        elif t <= t_end:
            poses[k] = T_world_target @ final((t - t_via) / (t_end - t_via))
        else:
            poses[k] = T_world_goal
    info = {
        "times": times,
        "phases": {"attach": (0.0, t_attach), "transport": (t_attach, t_via), "final": (t_via, t_end),
                   "hold": (t_end, T)},
        "peak": float(peak),
        "T_world_via": T_world_via,
        "T_world_goal": T_world_goal,
        "final_action": task["final_action"]["type"],
    }
    return poses, info


def _tilt(fa: dict, s: float) -> np.ndarray:
    """The object-frame rotation by ``s`` x ``angle_deg`` about ``axis`` through ``pivot``."""
    axis = np.asarray(fa["axis"], dtype=float)
    pivot = np.asarray(fa["pivot"], dtype=float)
    R = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.deg2rad(float(fa["angle_deg"])) * s)
    return se3.trans(*pivot) @ se3.make(R, np.zeros(3)) @ se3.trans(*(-pivot))


def via_pose(task: dict) -> np.ndarray:
    """``T_target_grasp`` where the transport ends and the final action begins."""
    task = load_task(task, require_success=False)
    fa = task["final_action"]
    G_t = goal_pose(task)
    if fa["type"] == "tilt":
        return G_t @ _tilt(fa, -1.0)
    via_t = G_t.copy()
    via_t[:3, 3] = np.asarray(fa["via"], dtype=float)
    return via_t


def final_motion(task: dict):
    """``u -> T_target_grasp`` (u in [0, 1]) of the task's final action, from the via to the goal pose."""
    task = load_task(task, require_success=False)
    fa = task["final_action"]
    kind = fa["type"]
    G_t, via_t = goal_pose(task), via_pose(task)
    if kind == "set_down":
        def f(u):
            sx, sz = float(min_jerk(u / 0.75)), float(min_jerk(u))
            a, b = via_t[:3, 3], G_t[:3, 3]
            Tt = se3.interpolate(via_t, G_t, sz)
            Tt[:3, 3] = [a[0] + sx * (b[0] - a[0]), a[1] + sx * (b[1] - a[1]), a[2] + sz * (b[2] - a[2])]
            return Tt
    elif kind == "slide_in":
        def f(u):
            return se3.interpolate(via_t, G_t, float(min_jerk(u)))
    elif kind == "tilt":
        def f(u):
            return via_t @ _tilt(fa, float(min_jerk(u)))
    else:  # pragma: no cover - load_task refuses it
        raise ValueError(f"unknown final action '{kind}' in task '{task['name']}'")
    return f


def _arc_fraction(poses: np.ndarray) -> np.ndarray:
    """Cumulative path length fraction (0 .. 1) of a pose track's translations."""
    seg = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    c = np.concatenate([[0.0], np.cumsum(seg)])
    return c / max(c[-1], 1e-9)


def inject_failure(poses: dict[str, np.ndarray], kind: str, rng: np.random.Generator,
                   task: dict | None = None) -> tuple[dict, dict]:
    """A failed video of kind ``kind`` from a good one.

    ``poses``: {"grasp": T x 4 x 4, "target": T x 4 x 4} world poses per frame (not modified).
    Returns the new poses and an info record ({"failure": kind, ...details}); ``morph`` leaves the poses
    alone and records a render-time effect in ``info["morph"]`` ({"start", "rgba" or "scale"}); with
    ``task`` given, a colour morph never picks the object's own colour."""
    g = np.array(poses["grasp"], dtype=float, copy=True)
    tg = np.array(poses["target"], dtype=float, copy=True)
    n = len(g)
    w = _arc_fraction(g)
    moving = np.nonzero((w > 0.02) & (w < 0.98))[0]
    lo, hi = (int(moving[0]), int(moving[-1])) if len(moving) else (n // 4, 3 * n // 4)
    info: dict = {"failure": kind}
    if kind == "jump":
        k = int(rng.integers(lo, max(hi - 4, lo + 1)))
        m = int(rng.integers(2, 5))
        d = rng.normal(size=3)
        d[2] = abs(d[2])
        d *= rng.uniform(0.1, 0.2) / np.linalg.norm(d)
        g[k:k + m, :3, 3] += d
        info.update(frames=list(range(k, min(k + m, n))), offset=d)
    elif kind == "stops_short":
        f = rng.uniform(0.5, 0.7)
        k = int(np.searchsorted(w, f))
        g[k:] = g[k]
        info.update(fraction=float(f), frame=k)
    elif kind == "wrong_final_pose":
        if rng.uniform() < 0.5:
            a = rng.uniform(0, 2 * np.pi)
            d = rng.uniform(0.05, 0.1) * np.array([np.cos(a), np.sin(a), 0.0])
            g[:, :3, 3] += w[:, None] * d
            info.update(offset=d)
        else:
            ang = rng.choice([-1, 1]) * np.deg2rad(rng.uniform(30, 60))
            for i in range(n):
                g[i] = g[i] @ se3.rot("z", w[i] * ang)
            info.update(yaw=float(ang))
    elif kind == "target_drift":
        a = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(0.05, 0.1) * np.array([np.cos(a), np.sin(a), 0.0])
        ang = rng.uniform(-0.3, 0.3)
        for i in range(n):
            tg[i] = se3.trans(*(w[i] * d)) @ tg[i] @ se3.rot("z", w[i] * ang)
        info.update(offset=d, yaw=float(ang))
    elif kind == "morph":
        k = int(rng.integers(lo, max(hi, lo + 1)))
        rec: dict = {"start": k}
        if rng.uniform() < 0.5:
            own = load_task(task, require_success=False)["grasp"]["color"] if task is not None else None
            names = [c for c in COLORS if c not in ("black", own)]
            c = names[int(rng.integers(len(names)))]
            rec.update(color=c, rgba=list(rgba(c)))
        else:
            rec.update(scale=float(rng.choice([rng.uniform(0.55, 0.75), rng.uniform(1.3, 1.6)])))
        info["morph"] = rec
    elif kind == "pass_through":
        # mid-transport the object's centre is pulled into the target's (a bump that is 1 at the middle)
        k = int(rng.integers(lo + (hi - lo) // 3, max(hi - (hi - lo) // 3, lo + 1)))
        half = max((hi - lo) // 3, 2)
        centre = se3.apply(tg[k], _target_body_point(task)[None])[0]
        bump = np.clip(1.0 - np.abs(np.arange(n) - k) / half, 0.0, 1.0)
        bump = bump * bump * (3 - 2 * bump)
        g[:, :3, 3] += bump[:, None] * (centre - g[k, :3, 3])
        info.update(frame=k, frames=[int(i) for i in np.nonzero(bump > 0.5)[0]])
    elif kind == "camera_moves":
        # the view pans: a turn of 4-8 degrees about a random axis and a 4-8 cm shift, eased in over the
        # transport (a generated video whose camera does not stay put)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        d = rng.normal(size=3)
        d *= rng.uniform(0.04, 0.08) / np.linalg.norm(d)
        info["camera"] = {"start": lo, "end": hi, "rotvec": list(axis * np.deg2rad(rng.uniform(4, 8))),
                          "shift": list(d)}
    else:
        raise ValueError(f"unknown failure '{kind}'; known: {', '.join(FAILURES)}")
    return {"grasp": g, "target": tg}, info


def _target_body_point(task: dict | None) -> np.ndarray:
    """A point of the target's body (its frame) at half its height: the one nearest to the middle of its
    bounding box (the middle itself may be empty: a bowl's hollow, a rack's L, a shelf's compartment)."""
    if task is None:
        return np.array([0.0, 0.0, 0.05])
    m = objects.mesh(load_task(task, require_success=False)["target"])
    pts = m.sample(4000, seed=0)
    (x0, y0, z0), (x1, y1, z1) = m.bounds
    band = pts[np.abs(pts[:, 2] - (z0 + z1) / 2) < 0.1 * (z1 - z0) + 1e-3]
    band = band if len(band) else pts
    c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
    return np.asarray(band[np.argmin(np.linalg.norm(band - c, axis=1))], dtype=float)


def camera_motion(info: dict | None, frame: int) -> np.ndarray | None:
    """``T_cam0_cam``: where the camera of frame ``frame`` is, in the frame-0 camera's frame (None: still)."""
    rec = (info or {}).get("camera")
    if not rec:
        return None
    s = float(min_jerk(np.clip((frame - rec["start"]) / max(rec["end"] - rec["start"], 1), 0.0, 1.0)))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(s * np.asarray(rec["rotvec"], dtype=float)).as_matrix()
    T[:3, 3] = s * np.asarray(rec["shift"], dtype=float)
    return T


def morph_effects(info: dict | None, frame: int) -> dict | None:
    """Render-time effects for frame ``frame`` of a video whose failure record is ``info``: the grasped
    object's look ({"rgba", "scale"}) and the camera's motion ({"camera": T_cam0_cam})."""
    out: dict = {}
    rec = (info or {}).get("morph")
    if rec and frame >= rec["start"]:
        out.update(rgba=rec.get("rgba"), scale=rec.get("scale"))
    cam = camera_motion(info, frame)
    if cam is not None:
        out["camera"] = cam
    return out or None
