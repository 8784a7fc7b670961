"""Pick with the Panda and an antipodal grasp: approach, close, lift 20 cm, carry 20 cm while turning the
wrist 30 deg, release. The mug is held by contact and friction only."""
import numpy as np
import pytest

from tests.robot._scene import make_robot, pick_and_carry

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
