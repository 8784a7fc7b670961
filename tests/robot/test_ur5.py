"""The UR5 from its YAML alone: an added parallel-jaw gripper, FK agreement, IK, a pick."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from registry import se3
from tests.robot._scene import build_scene, make_robot, pick_and_carry


@pytest.fixture(scope="module")
def ur5():
    return make_robot("ur5")


def test_ur5_compiles_with_added_gripper_and_fk_matches(ur5):
    model, data = build_scene(ur5)
    h = ur5.bind(model, data)
    h.reset()
    assert model.nu == 6 + 2
    assert h.gripper_opening() == pytest.approx(0.08, abs=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 6)
        h.reset(q)
        dt, dr = se3.distance(h.fk(q), h.ee_pose())
        assert dt < 1e-3 and dr < 1e-3
    q = h.ik(se3.trans(0.5, -0.1, 0.1) @ se3.rot("x", np.pi), h.home_q)
    assert q is not None


def test_ur5_base_offset(ur5):
    spec = mujoco.MjSpec()
    T_wb = se3.trans(-0.05, 0.1, 0.02) @ se3.rot("z", -0.5)
    ur5.attach(spec, T_wb)
    model = spec.compile()
    h = ur5.bind(model, mujoco.MjData(model))
    h.reset()
    assert np.allclose(h.T_world_base, T_wb, atol=1e-9)
    assert se3.distance(h.fk(h.home_q), h.ee_pose())[0] < 1e-6


def test_ur5_pick(ur5):
    for yaw in (0.4, -2.0, 2.4):
        out = pick_and_carry(ur5, yaw)
        assert out["ok"], out["stage"]
        assert out["slip"][0] < 0.01
