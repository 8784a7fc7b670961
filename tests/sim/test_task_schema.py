"""conf/task/*.yaml against the task schema (plugins/sim/task.py): the shipped tasks load, with every
default filled in; each kind of mistake is one ConfigError line naming the file and the key."""
import copy

import numpy as np
import pytest

import conf
from plugins.sim import objects
from plugins.sim.task import load_task, read_task
from registry.options import ConfigError

TASKS = ["insert", "stack", "align", "pour", "place", "hang"]
SRC = "conf/task/place.yaml"


@pytest.fixture
def raw():
    return conf.load("task", "place")


def fails(task, match):
    with pytest.raises(ConfigError) as e:
        load_task(task, SRC)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{SRC}: "), msg
    assert match in msg, msg
    return msg


@pytest.mark.parametrize("name", TASKS)
def test_shipped_tasks_load_complete_and_idempotent(name):
    t = read_task(name)
    for key in ("final_action", "release", "dwell", "particles", "camera"):
        assert key in t
    assert set(t["success"]) >= {"xy_tol", "z_tol", "tilt_tol_deg", "yaw_tol_deg", "particles_inside",
                                 "max_speed", "max_ang_speed"}
    assert "rpy" in t["goal"] and "rpy" in t["target"]["pose"] and "yaw" not in t["target"]["pose"]
    assert t["final_action"]["type"] in ("set_down", "slide_in", "tilt")
    assert load_task(t, "again") == t
    raw = conf.load("task", name)
    for k, v in raw.items():  # what the YAML says is kept
        if k not in ("target", "goal", "success", "final_action"):
            assert t[k] == v or isinstance(v, dict), k


def test_defaults_filled(raw):
    del raw["final_action"], raw["camera"], raw["release"], raw["scenes"]["min_clearance"]
    t = load_task(raw, SRC)
    assert t["final_action"] == {"type": "set_down", "via": raw["goal"]["xyz"]}
    assert t["release"] == "open" and t["dwell"] == 0.0 and t["particles"]["count"] == 0
    assert t["camera"] == {"pos": [0.5, -0.8, 0.5], "lookat": [0.5, 0.02, 0.12], "fovy": 60.0}
    assert t["scenes"]["min_clearance"] == 0.0
    assert t["success"]["max_speed"] == 0.05 and t["success"]["yaw_tol_deg"] is None
    assert t["grasp"]["condim"] == 4 and t["target"]["friction"] == 1.0
    assert t["target"]["pose"]["rpy"] == [0.0, 0.0, 3.14159265]
    tilt = load_task(read_task("pour"))["final_action"]
    assert tilt["pivot"] == [0.0, 0.0, 0.06] and "via" not in tilt


def test_unknown_key_with_did_you_mean(raw):
    raw["relase"] = "open"
    fails(raw, "relase: unknown key; did you mean 'release'?")


def test_unknown_nested_key(raw):
    raw["scenes"]["region"]["yaww"] = [0, 1]
    fails(raw, "scenes.region.yaww: unknown key; did you mean 'yaw'?")


def test_missing_required_key(raw):
    del raw["goal"]
    fails(raw, "goal: required key missing")
    raw = conf.load("task", "place")
    del raw["target"]["pose"]
    fails(raw, "target.pose: required key missing")


def test_unknown_object_type(raw):
    raw["grasp"]["type"] = "mugg"
    fails(raw, "grasp.type: unknown object type 'mugg'; did you mean 'mug'?")


def test_unknown_colour(raw):
    raw["target"]["color"] = "cyan"
    fails(raw, "target.color: unknown colour 'cyan'")


def test_unknown_final_action(raw):
    raw["final_action"]["type"] = "setdown"
    fails(raw, "final_action.type: unknown final action 'setdown'; did you mean 'set_down'?")


def test_final_action_keys_of_another_action(raw):
    raw["final_action"]["angle_deg"] = 30.0
    fails(raw, "final_action.angle_deg: only a tilt has it")
    pour = conf.load("task", "pour")
    del pour["final_action"]["angle_deg"]
    fails(pour, "final_action.angle_deg: required for a tilt")


def test_success_without_a_tolerance(raw):
    raw["success"] = {"max_speed": 0.1}
    fails(raw, "success: no tolerance given")
    raw["success"] = {}
    fails(raw, "success: no tolerance given")
    del raw["success"]
    fails(raw, "success: required key missing")


def test_demo_side_task_without_success(raw):
    """The flow hands the demo-making plugins the task without its evaluation-only keys; they accept it,
    the predicate does not."""
    from plugins.sim.success import success
    from plugins.sim.world import SimWorld

    for k in ("success", "release", "dwell", "particles"):
        raw.pop(k, None)
    t = load_task(raw, SRC, require_success=False)
    assert t["success"] is None and t["release"] == "open"
    assert load_task(t, SRC, require_success=False) == t  # idempotent here too
    w = SimWorld(raw)
    with pytest.raises(ConfigError, match="success: required key missing"):
        success(raw, w)
    w.close()


def test_misspelt_success_key(raw):
    raw["success"]["xy_toll"] = 0.03
    fails(raw, "success.xy_toll: unknown key; did you mean 'xy_tol'?")
    # a block of misspelt tolerances only is refused, never read as "nothing to check"
    fails({**raw, "success": {"tilt_tol": 15.0}}, "success.tilt_tol: unknown key; did you mean 'tilt_tol_deg'?")


def test_bad_values(raw):
    bad = copy.deepcopy(raw)
    bad["success"]["xy_tol"] = -0.01
    fails(bad, "success.xy_tol: must be > 0")
    bad = copy.deepcopy(raw)
    bad["success"]["z_tol"] = "1 cm"
    fails(bad, "success.z_tol: expected a number")
    bad = copy.deepcopy(raw)
    bad["release"] = "drop"
    fails(bad, "release: unknown release 'drop'")
    bad = copy.deepcopy(raw)
    bad["scenes"]["region"]["x"] = [0.6, 0.4]
    fails(bad, "scenes.region.x: an interval")
    bad = copy.deepcopy(raw)
    bad["target"]["pose"]["rpy"] = [0, 0, 1]
    fails(bad, "target.pose.yaw: give rpy or yaw, not both")
    bad = copy.deepcopy(raw)
    bad["success"]["particles_inside"] = 0.5
    fails(bad, "success.particles_inside: needs water to count")


@pytest.mark.parametrize("prompt", ["", "   "])
def test_empty_prompt(raw, prompt):
    raw["prompt"] = prompt
    fails(raw, "prompt: must not be empty")


def test_goal_outside_the_target(raw):
    lo, hi = objects.mesh(raw["target"]).bounds
    raw["goal"]["xyz"] = [float(hi[0]) + 0.3, 0.0, 0.015]  # 30 cm in front of the coffee machine
    fails(raw, "goal.xyz:")
    raw["goal"]["xyz"] = [0.0, 0.0, float(hi[2]) + 0.25]  # far above it
    fails(raw, "goal.xyz:")
    raw["goal"]["xyz"] = [0.0, 0.0, float(hi[2]) + 0.01]  # just on top: fine
    load_task(raw, SRC)


def test_loaded_task_is_a_fresh_plain_dict(raw):
    a = load_task(raw, SRC)
    a["grasp"]["mass"] = 99.0
    assert load_task(raw, SRC)["grasp"]["mass"] == raw["grasp"]["mass"]
    assert isinstance(a["goal"]["xyz"], list) and np.allclose(a["goal"]["xyz"], raw["goal"]["xyz"])


def test_omegaconf_task_loads():
    from omegaconf import OmegaConf

    raw = conf.load("task", "hang")
    assert load_task(OmegaConf.create(raw), "x") == load_task(raw, "y")


def test_object_dims_a_builder_refuses(raw):
    raw["grasp"]["dims"]["radius"] = "big"
    fails(raw, "grasp.dims: cannot build a 'mug'")


def test_misspelt_tolerance_never_passes_an_episode(raw):
    """The predicate loads the task: a misspelt tolerance is an error, not a check that is skipped."""
    from plugins.sim.success import success
    from plugins.sim.task import target_pose
    from plugins.sim.world import SimWorld
    from registry import se3

    w = SimWorld(raw)
    w.set_pose("grasp", target_pose(raw) @ se3.trans(x=0.3))  # nowhere near the goal
    assert not success(raw, w)[0]
    bad = {**raw, "success": {"xy_tl": 0.03, "z_tol": 0.01}}
    with pytest.raises(ConfigError, match="success.xy_tl: unknown key; did you mean 'xy_tol'"):
        success(bad, w)
    with pytest.raises(ConfigError, match="success: no tolerance"):
        success({**raw, "success": {"max_speed": 1.0}}, w)
    w.close()
