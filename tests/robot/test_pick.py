"""Pick with the Panda and an antipodal grasp: approach, close, lift 20 cm, carry 20 cm while turning the
wrist 30 deg, release. The mug is held by contact and friction only."""
import numpy as np
import pytest

from tests.robot._scene import make_robot, pick_and_carry, robot_options

YAWS = [0.0, 1.3, 2.6, -0.9, -2.2]


@pytest.fixture(scope="module")
def panda():
    return make_robot("panda")


@pytest.mark.parametrize("elliptic", [True, False], ids=["elliptic", "pyramidal"])
def test_pick_carry_release(panda, elliptic):
    rng = np.random.default_rng(7)
    results = []
    for yaw in YAWS:
        xy = (rng.uniform(0.40, 0.60), rng.uniform(-0.26, -0.07))
        out = pick_and_carry(panda, yaw, elliptic=elliptic, xy=xy)
        results.append(out)
        print(f"yaw {yaw:+.2f} xy {np.round(xy, 3)} stage {out['stage']} ok {out['ok']} "
              f"carry_err {np.round(out.get('carry_err', (np.nan, np.nan)), 4)} "
              f"slip {np.round(out.get('slip', (np.nan, np.nan)), 4)}")
    ok = [r["ok"] for r in results]
    print(f"pick success ({'elliptic' if elliptic else 'pyramidal'}): {sum(ok)}/{len(ok)}")
    assert all(r["stage"] == "done" for r in results)
    assert sum(ok) == len(ok)
    for r in results:
        assert r["touching"]
        assert 0.055 < r["opening_closed"] < 0.07  # stopped on the mug's wall, not through it
        assert r["z_held"] > 0.18  # lifted with the hand
        assert r["slip"][0] < 0.01 and r["slip"][1] < np.deg2rad(5)
        assert r["z_released"] < 0.08  # dropped when released


def held_shift(robot, force_axis: int, newtons: float = 3.0, seconds: float = 2.0) -> float:
    """The mug grasped and lifted 10 cm, then pushed for ``seconds`` by a steady ``newtons`` along the
    hand's axis ``force_axis`` (1: the closing axis, 2: the approach): how far it moved in the hand (m)."""
    from plugins.robot import motion
    from tests.robot._scene import body_pose, grasp_mug
    from registry import se3

    out, sim = grasp_mug(robot, 0.4)
    assert sim is not None and out["touching"], out["stage"]
    model, data, h, step, T_g, T_ee_obj = sim
    assert motion.move_ee_linear(step, h, h.ee_pose(), se3.trans(z=0.1) @ T_g, duration=1.0, n_waypoints=6)
    motion.hold(step, h, 0.2)
    mug = model.body("mug").id
    start = se3.inv(h.ee_pose()) @ body_pose(model, data, "mug")
    data.xfrc_applied[mug, :3] = newtons * h.ee_pose()[:3, force_axis]
    motion.hold(step, h, seconds)
    data.xfrc_applied[mug] = 0.0
    return float(np.linalg.norm((se3.inv(h.ee_pose()) @ body_pose(model, data, "mug"))[:3, 3] - start[:3, 3]))


def test_the_pads_damping_stops_creep_and_centred_fingers_stop_drift(panda):
    """A steady 20 N along the approach (a sixth of what friction holds), on fingers held symmetric: the
    pads' contact damping keeps their soft friction from creeping (at 150 N s/m a pitcher squeezed off
    its axis pushed on the pads like that and crept out of them). 3 N (twice the mug's weight) along the
    closing axis moves the pair of separately driven fingers with the mug between them, unless
    ``gripper.centred`` holds them symmetric (off by default: see conf/robot/panda.yaml)."""
    gripper = dict(robot_options("panda")["gripper"])
    centred = make_robot("panda", gripper={**gripper, "centred": True})
    damped = held_shift(centred, 2, newtons=20.0, seconds=3.0)
    creeping = held_shift(make_robot("panda", gripper={**gripper, "centred": True, "solref": [-40000, -150]}),
                          2, newtons=20.0, seconds=3.0)
    drift = held_shift(panda, 1)
    held = held_shift(centred, 1)
    print(f"shift in the hand: approach {damped * 1e3:.2f} mm (pads' damping 150: {creeping * 1e3:.2f}), "
          f"closing {drift * 1e3:.2f} mm (fingers centred: {held * 1e3:.2f})")
    assert damped < 0.001 and creeping > 0.002
    assert held < 0.002 and drift > 0.005
