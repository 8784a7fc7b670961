"""``python -m flows.bench_ik``: the arm IK's time per call and what it finds, per robot.

Three kinds of goal, fixed by ``--seed``: poses the arm reaches (the FK of random joint values inside
90% of the limits) solved from home with the configured restarts; the same poses solved ``local`` (no
restarts, as a path step) from joint values 0.2 rad off; and poses out of reach (1.15-1.5 m out from
the base's axis), which must come back None. Unreachable goals cost the
most: the grasp choice of an episode tries many (on place/panda's TINY episode, 1424 of 5482 CLIK runs
failed and spent 86% of the iterations).
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from registry import se3


def goals(kin, n: int, seed: int):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(kin.lower), kin.lower, -np.pi) * 0.9
    hi = np.where(np.isfinite(kin.upper), kin.upper, np.pi) * 0.9
    q_true = [rng.uniform(lo, hi) for _ in range(n)]
    reach = [kin.fk(q) for q in q_true]
    near = [np.clip(q + rng.uniform(-0.2, 0.2, len(q)), kin.lower, kin.upper) for q in q_true]
    far = []
    for _ in range(n):  # 1.15-1.5 m out from the base's axis, past either arm's reach with its hand
        d, a = rng.uniform(1.15, 1.5), rng.uniform(-np.pi, np.pi)
        far.append(se3.trans(d * np.cos(a), d * np.sin(a), rng.uniform(0.0, 0.5)) @ se3.rot("x", np.pi))
    return reach, near, far


def run_kind(kin, c, T_goals, seeds, restarts: int):
    found, errs, t0 = 0, [], time.perf_counter()
    for T, q0 in zip(T_goals, seeds):
        q = kin.ik(T, q0, restarts=restarts, iters=c.iters, damping=c.damping, pos_tol=c.pos_tol,
                   rot_tol=np.deg2rad(c.rot_tol_deg))
        if q is not None:
            found += 1
            errs.append(se3.distance(kin.fk(q), T))
    ms = (time.perf_counter() - t0) / len(T_goals) * 1e3
    e = np.array(errs) if errs else np.zeros((1, 2))
    return ms, found, float(np.median(e[:, 0]) * 1e3), float(np.degrees(np.median(e[:, 1])))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m flows.bench_ik", description=__doc__.split("\n")[0])
    ap.add_argument("--robots", default="panda,ur5")
    ap.add_argument("-n", type=int, default=100, help="goals of each kind per robot")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    import conf
    from plugins.robot.urdf import UrdfRobot

    print("| robot | goals | n | ms per call | found | median error (mm, deg) |")
    print("|---|---|---:|---:|---:|---:|")
    for name in a.robots.split(","):
        robot = UrdfRobot(**conf.options("robot", name))
        kin, c = robot.kin, robot.opts.ik
        reach, near, far = goals(kin, a.n, a.seed)
        home = [robot.home_q] * a.n
        for label, T_goals, seeds, restarts in (("reachable, from home", reach, home, c.restarts),
                                                ("reachable, local from 0.2 rad off", reach, near, 0),
                                                ("out of reach", far, home, c.restarts)):
            ms, found, e_mm, e_deg = run_kind(kin, c, T_goals, seeds, restarts)
            print(f"| {name} | {label} | {a.n} | {ms:.2f} | {found}/{a.n} | {e_mm:.2f}, {e_deg:.2f} |", flush=True)


if __name__ == "__main__":
    main()
