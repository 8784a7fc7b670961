import numpy as np
import pytest

from plugins.sim import objects
from plugins.sim.puppet import FAILURES, camera_motion, inject_failure, peak_clearance, puppet_path
from plugins.sim.scenes import sample_scenes
from plugins.sim.task import goal_pose, load_task, target_pose


def paths(task, n_scenes=6, n_seeds=4):
    for T0 in sample_scenes(task, n_scenes):
        for s in range(n_seeds):
            P, info = puppet_path(T0, target_pose(task), task, np.random.default_rng(s))
            yield T0, P, info


def test_path_reaches_goal_and_holds(task):
    G = target_pose(task) @ goal_pose(task)
    for T0, P, info in paths(task):
        assert P.shape == (81, 4, 4)
        assert np.allclose(P[-1], G, atol=1e-9)
        t = info["times"]
        still0 = t <= info["phases"]["attach"][1]
        assert t[still0][-1] >= 0.45 and np.allclose(P[still0], T0)
        hold = t >= info["phases"]["hold"][0]
        assert hold.sum() >= 5 and np.allclose(P[hold], G)
        # upright throughout, yaw as a single z-axis rotation
        assert np.allclose(P[:, :3, 2], [0, 0, 1], atol=1e-9)


def test_peak_clearance_and_arch(task):
    need = max(1.5 * objects.height(task["grasp"]), 0.25)
    assert peak_clearance(task) == pytest.approx(need)
    for T0, P, info in paths(task):
        t = info["times"]
        a, b = info["phases"]["transport"]
        m = (t >= a) & (t <= b)
        z = P[m, 2, 3]
        k = int(np.argmax(z))
        assert z[k] >= need
        assert 0.25 < k / (m.sum() - 1) < 0.75  # near the middle
        dz = np.diff(z)
        assert np.all(dz[:k] > 0) and np.all(dz[k + 1:] < 0)  # up then down, no plateau
        # never backs away: horizontal distance to the via point keeps shrinking
        d = np.linalg.norm(P[m, :2, 3] - info["T_world_via"][:2, 3], axis=1)
        assert np.all(np.diff(d) <= 1e-9)


def test_path_varies_per_seed(task):
    T0 = sample_scenes(task, 1)[0]
    P1, _ = puppet_path(T0, target_pose(task), task, np.random.default_rng(1))
    P2, _ = puppet_path(T0, target_pose(task), task, np.random.default_rng(2))
    assert np.abs(P1[:, :3, 3] - P2[:, :3, 3]).max() > 0.02


def test_path_clears_the_target(task):
    """Outside the final action, the object's footprint disc never enters the target's footprint
    while it is lower than the target's top."""
    lo, hi = objects.mesh(task["target"]).bounds
    rad = objects.footprint_radius(task["grasp"])
    Tt_inv = np.linalg.inv(target_pose(task))
    for _, P, info in paths(task):
        t = info["times"]
        m = t <= info["phases"]["final"][0]
        for T in P[m]:
            p = (Tt_inv @ T)[:3, 3]
            gap = np.linalg.norm(np.maximum(np.maximum(lo[:2] - p[:2], p[:2] - hi[:2]), 0))
            assert gap > rad or p[2] > hi[2]


@pytest.mark.parametrize("kind", FAILURES)
def test_failure_injection(task, kind):
    T0 = sample_scenes(task, 1)[0]
    Tt = target_pose(task)
    P, _ = puppet_path(T0, Tt, task, np.random.default_rng(0))
    poses = {"grasp": P, "target": np.repeat(Tt[None], len(P), axis=0)}
    new, info = inject_failure(poses, kind, np.random.default_rng(3), task)
    assert info["failure"] == kind
    assert np.allclose(poses["grasp"], P)  # input untouched
    g, tg = new["grasp"], new["target"]
    G = P[-1]
    moved = np.linalg.norm(g[:, :3, 3] - P[:, :3, 3], axis=1)
    if kind == "jump":
        assert 2 <= (moved > 0.09).sum() <= 4 and (moved > 1e-9).sum() == (moved > 0.09).sum()
        assert np.allclose(g[-1], G)
    elif kind == "stops_short":
        assert np.linalg.norm(g[-1, :3, 3] - G[:3, 3]) > 0.1
        assert np.allclose(g[-10:], g[-1])
    elif kind == "wrong_final_pose":
        dt = np.linalg.norm(g[-1, :3, 3] - G[:3, 3])
        ang = np.degrees(np.arccos(np.clip((np.trace(G[:3, :3].T @ g[-1, :3, :3]) - 1) / 2, -1, 1)))
        assert 0.05 - 1e-9 <= dt <= 0.1 + 1e-9 or ang >= 30 - 1e-6
    elif kind == "target_drift":
        assert np.allclose(g, P)
        drift = np.linalg.norm(tg[-1, :3, 3] - Tt[:3, 3])
        assert 0.05 - 1e-9 <= drift <= 0.1 + 1e-9 and np.allclose(tg[0], Tt)
    elif kind == "morph":
        assert np.allclose(g, P) and np.allclose(tg, poses["target"])
        rec = info["morph"]
        assert "start" in rec and (rec.get("rgba") is not None or rec.get("scale") is not None)
        if rec.get("color"):
            assert rec["color"] != task["grasp"]["color"]
    elif kind == "pass_through":  # mid-way the object's centre is on the target's body
        k = info["frame"]
        body = objects.mesh(load_task(task, require_success=False)["target"]).sample(4000, seed=0)
        centre = np.linalg.inv(tg[k]) @ np.append(g[k, :3, 3], 1.0)
        assert np.linalg.norm(body - centre[:3], axis=1).min() < 1e-6
        assert np.allclose(g[-1], G) and np.allclose(g[0], P[0])
    elif kind == "camera_moves":
        assert np.allclose(g, P) and np.allclose(tg, poses["target"])
        first, last = camera_motion(info, 0), camera_motion(info, len(P) - 1)
        assert np.allclose(first, np.eye(4))
        assert 0.04 - 1e-9 <= np.linalg.norm(last[:3, 3]) <= 0.08 + 1e-9
    with pytest.raises(ValueError):
        inject_failure(poses, "explode", np.random.default_rng(0))
