"""The gantry fixture: a robot written against the contract alone attaches, binds, reaches IK targets,
grips and lifts a box with the shared motion primitives, and answers the collision query."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from plugins.robot import motion
from registry import se3
from registry.contracts import RobotHandle, RobotPlugin
from tests.robot.gantry import GantryRobot

BOX = (0.02, 0.02, 0.025)  # half sizes: 4 cm wide


def scene(robot, T_wb=np.eye(4)):
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[1.0, 1.0, 0.02], pos=[0.4, 0, -0.02])
    box = spec.worldbody.add_body(name="box", pos=[0.5, 0.1, BOX[2]])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=BOX, mass=0.1, friction=[1.0, 0.01, 0.0001], condim=4)
    robot.attach(spec, T_wb)
    model = spec.compile()
    data = mujoco.MjData(model)
    h = robot.bind(model, data)
    h.reset()
    return model, data, h


@pytest.fixture()
def gantry():
    return GantryRobot()


def test_contract_only(gantry):
    assert isinstance(gantry, RobotPlugin) and gantry.label == "gantry"
    model, data, h = scene(gantry)
    assert isinstance(h, RobotHandle)
    assert h.timestep == pytest.approx(0.002)
    assert gantry.gripper.spheres.shape[1] == 4 and gantry.gripper.max_opening == pytest.approx(0.08)
    assert h.gripper_opening() == pytest.approx(h.max_opening)
    assert np.allclose(h.q(), h.home_q) and np.allclose(h.target(), h.home_q) and not h.qd().any()


def test_fk_matches_mujoco_and_ik_reaches(gantry):
    T_wb = se3.trans(0.05, -0.1, 0.02) @ se3.rot("z", 0.3)
    model, data, h = scene(gantry, T_wb)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = np.concatenate([rng.uniform(-0.5, 0.5, 3), rng.uniform(-3, 3, 1), rng.uniform(-1.4, 1.4, 1),
                            rng.uniform(-3, 3, 1)])
        h.reset(q)
        dt, dr = se3.distance(h.fk(q), h.ee_pose())
        assert dt < 1e-9 and dr < 1e-9
        T = h.fk(q)
        q_ik = h.ik(T, h.home_q)
        assert q_ik is not None
        dt, dr = se3.distance(h.fk(q_ik), T)
        assert dt < 1e-9 and dr < 1e-7
    assert h.ik(se3.trans(5.0, 0, 0.3) @ se3.rot("x", np.pi)) is None


def test_grips_and_lifts_a_box(gantry):
    model, data, h = scene(gantry)
    box = model.body("box").id

    def step():
        mujoco.mj_step(model, data)

    motion.hold(step, h, 0.2)
    T_grasp = se3.trans(0.5, 0.1, BOX[2]) @ se3.rot("z", 0.3) @ se3.rot("x", np.pi)
    T_pre = T_grasp @ se3.trans(z=-0.1)
    q_pre = h.ik(T_pre, h.home_q)
    assert q_pre is not None and not h.arm_collides(q_pre)
    assert motion.move_to(step, h, q_pre, duration=1.0)
    assert motion.move_ee_linear(step, h, h.ee_pose(), T_grasp, duration=1.0, n_waypoints=6)
    assert se3.distance(h.ee_pose(), T_grasp)[0] < 0.003
    opening = motion.actuate_gripper(step, h, True, 0.5)
    assert opening == pytest.approx(2 * BOX[0], abs=0.004)  # stopped on the box
    assert h.touching(box) and not h.touching(0)
    T_up = se3.trans(z=0.15) @ h.ee_pose()
    assert motion.move_ee_linear(step, h, h.ee_pose(), T_up, duration=1.0)
    motion.hold(step, h, 0.3)
    assert data.xpos[box][2] > BOX[2] + 0.13 and h.touching(box)
    motion.actuate_gripper(step, h, False, 0.8)
    assert data.xpos[box][2] < BOX[2] + 0.01  # dropped


def test_arm_collides_with_the_table_unless_ignored(gantry):
    model, data, h = scene(gantry)
    q_low = h.ik(se3.trans(0.2, -0.3, -0.06) @ se3.rot("x", np.pi), h.home_q)  # the palm in the table
    qpos = data.qpos.copy()
    assert h.arm_collides(q_low, [])
    assert not h.arm_collides(q_low, [0])  # the table is a geom of the world body
    assert np.array_equal(data.qpos, qpos)  # state restored
    q_box = h.ik(se3.trans(0.5, 0.1, 0.0) @ se3.rot("x", np.pi), h.home_q)  # palm in the box, fingers in the table
    assert h.arm_collides(q_box, []) and not h.arm_collides(q_box, [model.body("box").id])
