"""UrdfRobot (Panda): YAML -> MjSpec, Pinocchio FK vs MuJoCo, IK, errors, motion primitives."""
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

from registry import se3
from tests.robot._scene import build_scene, make_robot, robot_options


@pytest.fixture(scope="module")
def panda():
    return make_robot("panda")


@pytest.fixture()
def sim(panda):
    model, data = build_scene(panda)
    handle = panda.bind(model, data)
    handle.reset()
    return model, data, handle


def test_yaml_loads_and_spec_compiles(panda, sim):
    model, data, h = sim
    assert panda.label == "panda"
    assert model.nu == 7 + 2  # arm + one actuator per finger
    names = [model.actuator(i).name for i in range(model.nu)]
    assert all(n.startswith("panda/") for n in names)
    assert model.site("panda/grasp").id >= 0
    assert np.allclose(h.q(), h.home_q)
    assert h.gripper_opening() == pytest.approx(h.max_opening, abs=1e-6)
    # gravity compensation on the robot bodies, none on the mug
    rb = [model.body(i).name for i in range(model.nbody) if model.body(i).name.startswith("panda/")]
    assert all(model.body_gravcomp[model.body(n).id] == 1.0 for n in rb)
    assert model.body_gravcomp[model.body("mug").id] == 0.0
    # at home, holding still: no drift
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.max(np.abs(h.q() - h.home_q)) < 1e-3


def test_base_transform_is_respected(panda):
    spec = mujoco.MjSpec()
    T_wb = se3.trans(0.1, -0.2, 0.05) @ se3.rot("z", 0.7)
    panda.attach(spec, T_wb)
    model = spec.compile()
    data = mujoco.MjData(model)
    h = panda.bind(model, data)
    assert np.allclose(h.T_world_base, T_wb, atol=1e-9)
    h.reset()
    assert np.abs(h.fk(h.home_q) - h.ee_pose()).max() < 1e-6


def test_pinocchio_fk_matches_mujoco(sim):
    model, data, h = sim
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(h.lower, h.upper)
        h.reset(q)
        dt, dr = se3.distance(h.fk(q), h.ee_pose())
        assert dt < 1e-3 and dr < 1e-3


def test_ik_reaches_reachable_poses(sim):
    model, data, h = sim
    rng = np.random.default_rng(1)
    for _ in range(10):
        q_true = rng.uniform(h.lower * 0.8, h.upper * 0.8)
        T = h.fk(q_true)
        q = h.ik(T, h.home_q)
        assert q is not None
        assert np.all(q >= h.lower - 1e-9) and np.all(q <= h.upper + 1e-9)
        h.reset(q)
        dt, dr = se3.distance(h.ee_pose(), T)
        assert dt < 0.005 and dr < np.deg2rad(3.0)


def test_ik_table_top_poses_and_unreachable(sim):
    model, data, h = sim
    down = se3.rot("x", np.pi)  # z pointing down
    for x, y, z in [(0.4, -0.2, 0.05), (0.6, 0.2, 0.1), (0.5, -0.05, 0.3)]:
        q = h.ik(se3.trans(x, y, z) @ down, h.home_q)
        assert q is not None
    assert h.ik(se3.trans(1.5, 0.0, 0.3) @ down, h.home_q) is None


def test_missing_description_one_line_error():
    opts = robot_options("panda")
    opts["description"] = "example-robot-data/robots/nope/urdf/nope.urdf"
    from plugins.robot.urdf import UrdfRobot
    from registry.options import ConfigError

    with pytest.raises(ConfigError) as e:  # when the options are parsed, before anything is built
        UrdfRobot(**opts)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("robot.description: file not found: ") and msg.endswith("nope.urdf")


def test_motion_move_to_and_linear(sim):
    from plugins.robot import motion

    model, data, h = sim

    def step():
        mujoco.mj_step(model, data)

    q_goal = h.home_q + np.array([0.3, 0.2, -0.2, 0.3, 0.2, -0.3, 0.4])
    assert motion.move_to(step, h, q_goal, duration=1.0)
    assert np.max(np.abs(h.q() - q_goal)) < 2e-3
    T0 = h.ee_pose()
    T1 = se3.trans(0.0, 0.1, -0.1) @ T0
    assert motion.move_ee_linear(step, h, T0, T1, duration=1.0, n_waypoints=8)
    dt, dr = se3.distance(h.ee_pose(), T1)
    assert dt < 0.003 and dr < np.deg2rad(1.0)
    q_before = h.q()
    assert not motion.move_ee_linear(step, h, T1, se3.trans(1.5, 0, 0) @ T1, duration=0.5)
    assert np.allclose(h.q(), q_before, atol=1e-6)  # did not move


def test_gripper_closes_and_opens(sim):
    from plugins.robot import motion

    model, data, h = sim

    def step():
        mujoco.mj_step(model, data)

    assert motion.actuate_gripper(step, h, True, 0.5) < 0.003
    assert motion.actuate_gripper(step, h, False, 0.5) > h.max_opening - 0.003


def test_entry_points_load_from_yaml():
    import yaml

    import registry
    from tests.robot._scene import CONF

    cfg = yaml.safe_load((CONF / "robot" / "panda.yaml").read_text())
    robot = registry.load("robot", cfg["name"], **{k: v for k, v in cfg.items() if k != "name"})
    assert type(robot).__name__ == "UrdfRobot"
    gcfg = yaml.safe_load((CONF / "grasp" / "antipodal.yaml").read_text())
    grasp = registry.load("grasp", gcfg["name"], **{k: v for k, v in gcfg.items() if k != "name"})
    assert type(grasp).__name__ == "AntipodalGrasp" and grasp.n_samples == gcfg["n_samples"]


def test_options_typed_and_checked():
    from plugins.robot.urdf import UrdfRobot
    from registry.options import ConfigError
    from tests.robot._scene import make_robot

    for name in ("panda", "ur5", "xarm7"):
        opts = robot_options(name)
        robot = make_robot(name)
        assert set(opts) <= set(robot.options)  # every YAML key is a declared option
        assert robot.opts.arm_joints == tuple(opts["arm_joints"]) and robot.opts.ik.restarts == 8
    bad = robot_options("panda")
    bad["home"] = bad["home"][:6]
    with pytest.raises(ConfigError, match=r"^robot\.home: 6 values for 7 arm joints$"):
        UrdfRobot(**bad)
    import registry

    assert registry.parse_options("robot", "urdf", robot_options("panda"))["ik"]["seed"] == 0
    with pytest.raises(ConfigError, match=r"^robot\.home: 6 values for 7 arm joints$"):
        registry.parse_options("robot", "urdf", bad)  # at the flow's start, before any node runs
    bad = robot_options("panda")
    bad["ik"]["restart"] = 3
    with pytest.raises(ConfigError, match=r"^robot\.ik\.restart: not an option; did you mean 'restarts'"):
        UrdfRobot(**bad)


def test_ik_is_deterministic_per_call(sim):
    model, data, h = sim
    down = se3.rot("x", np.pi)
    far = se3.trans(0.3, -0.5, 0.1) @ down  # from this seed, found by a restart only
    seed = h.home_q + 1.5
    first = h.ik(far, seed)
    assert first is not None
    for T in (se3.trans(-0.4, 0.2, 0.3) @ down, se3.trans(1.5, 0.0, 0.3) @ down, far):
        h.ik(T, seed)  # calls that draw restarts
    assert np.array_equal(h.ik(far, seed), first)


def test_local_ik_searches_from_its_seed_only(sim):
    """A path step (``local``) does not restart elsewhere: a pose that only a restart reaches from the
    seed is missed, and a step from a solution stays on its branch."""
    model, data, h = sim
    down = se3.rot("x", np.pi)
    far = se3.trans(0.3, -0.5, 0.1) @ down
    seed = h.home_q + 1.5
    q = h.ik(far, seed)
    assert q is not None and h.ik(far, seed, local=True) is None
    q_step = h.ik(se3.trans(0.31, -0.5, 0.1) @ down, q, local=True)
    assert q_step is not None and np.abs(q_step - q).max() < 0.1


def test_arm_collides(sim):
    model, data, h = sim
    down = se3.rot("x", np.pi)
    q_free = h.ik(se3.trans(0.45, 0.2, 0.2) @ down, h.home_q)
    q_deep = h.ik(se3.trans(0.45, 0.2, -0.06) @ down, h.home_q)  # the hand in the table (a world geom)
    qpos = data.qpos.copy()
    assert not h.arm_collides(q_free, [])
    assert h.arm_collides(q_deep, [])
    assert not h.arm_collides(q_deep, [0])
    assert np.array_equal(data.qpos, qpos)
    # the robot's bodies: the ones under its root body (as the evaluation loop used to collect them)
    root = model.body_rootid[h.root_body]
    assert h.robot_bodies == set(np.nonzero(model.body_rootid == root)[0].tolist())


def test_arm_collides_with_a_perceived_mesh(sim):
    """A reconstructed obstacle (a triangle mesh at a perceived pose) is checked like a body: a 6 cm box
    around the hand is hit, the same box 40 cm away is not, and the state is left as it was."""
    import trimesh

    from registry.artifacts import Mesh

    model, data, h = sim
    down = se3.rot("x", np.pi)
    q = h.ik(se3.trans(0.45, 0.2, 0.3) @ down, h.home_q)
    box = trimesh.creation.box([0.06, 0.06, 0.06])
    seen = Mesh("seen box", box.vertices, box.faces)
    T_hand = h.fk(q) @ se3.trans(z=-0.06)  # the hand's body, behind the grasp point
    qpos = data.qpos.copy()
    assert not h.arm_collides(q, [])
    assert h.arm_collides(q, [], [(seen, T_hand)])
    assert not h.arm_collides(q, [], [(seen, se3.trans(0.0, 0.4, 0.0) @ T_hand)])
    assert np.array_equal(data.qpos, qpos)


class _CountingPin:
    """Pinocchio with its forward-kinematics calls counted (one per CLIK iteration)."""

    def __init__(self, pin):
        self._pin, self.fk_calls = pin, 0

    def __getattr__(self, name):
        return getattr(self._pin, name)

    def framesForwardKinematics(self, *args):
        self.fk_calls += 1
        return self._pin.framesForwardKinematics(*args)


def test_ik_gives_up_early_out_of_reach_and_still_finds_what_the_full_search_finds(panda):
    """A CLIK run stops once its error stops shrinking: out of reach that is a fraction of the full 150
    iterations per seed, and from 40 random seeds (a third converge, some slowly) it reaches
    every goal that running every seed to the end reaches."""
    kin, rng = panda.kin, np.random.default_rng(3)
    down = se3.rot("x", np.pi)
    far = [se3.trans(1.3 * np.cos(a), 1.3 * np.sin(a), 0.2) @ down for a in np.linspace(-np.pi, np.pi, 5)]
    reach = [kin.fk(rng.uniform(kin.lower, kin.upper) * 0.9) for _ in range(40)]
    seeds = [rng.uniform(kin.lower, kin.upper) for _ in range(40)]
    found, cost = {}, {}
    for stall in (kin.STALL_ITERS, 10**9):
        kin.STALL_ITERS, kin.pin = stall, _CountingPin(kin.pin)
        try:
            assert all(kin.ik(T, panda.home_q) is None for T in far)
            cost[stall] = kin.pin.fk_calls
            found[stall] = [kin.ik(T, q0, restarts=0) is not None for T, q0 in zip(reach, seeds)]
        finally:
            kin.pin = kin.pin._pin
            del kin.STALL_ITERS  # back to the class's
    rule, full = kin.STALL_ITERS, 10**9
    assert cost[rule] < 0.5 * cost[full], cost
    assert sum(found[full]) >= 10, "enough of the seeds converge to tell"
    assert found[rule] == found[full]
