"""The seed's six tasks as YAMLs over the object library: each builds, rests, and its physical predicate
accepts the goal state and rejects others; the final actions move the object the way the task says."""
import numpy as np
import pytest

import conf
from plugins.prompter.template import TemplatePrompter
from plugins.sim import objects
from plugins.sim.shapes import hook_seat
from plugins.sim.vessels import inside
from plugins.sim.puppet import final_motion, puppet_path, via_pose
from plugins.sim.scenes import sample_scenes
from plugins.sim.success import success
from plugins.sim.task import goal_pose, target_pose
from plugins.sim.world import SimWorld
from registry import se3

TASKS = ["insert", "stack", "align", "pour", "place", "hang"]


@pytest.fixture(scope="module", params=TASKS)
def task(request):
    return conf.load("task", request.param)


def test_objects_are_convex_parts_resting_on_the_table(task):
    for role in ("grasp", "target"):
        parts = objects.parts(task[role])
        assert parts and {p.kind for p in parts} <= {"box", "cylinder"}
        assert objects.mesh(task[role]).bounds[0, 2] == pytest.approx(0.0, abs=1e-3)


def test_grasped_object_rests_where_it_is_put(task):
    w = SimWorld(task, particles=True)
    T0 = sample_scenes(task, 1)[0]
    w.set_pose("grasp", T0)
    w.fill_particles()
    w.settle(1.0)
    dt, dr = se3.distance(w.pose("grasp"), T0)
    assert dt < 0.003 and np.degrees(dr) < 2.0
    w.close()


def test_puppet_path_ends_at_the_goal(task):
    T0 = sample_scenes(task, 1)[0]
    poses, info = puppet_path(T0, target_pose(task), task, np.random.default_rng(0))
    dt, dr = se3.distance(poses[-1], target_pose(task) @ goal_pose(task))
    assert dt < 1e-6 and dr < 1e-6
    assert info["final_action"] == task["final_action"]["type"]


def test_prompter_names_the_task_objects(task):
    w = SimWorld(task)
    images = []
    for T in sample_scenes(task, 3):
        w.set_pose("grasp", T)
        images.append(w.render_rgb())
    w.close()
    p = TemplatePrompter().expand(task["prompt"], images)
    assert (p.grasp, p.target) == (task["grasp"]["name"], task["target"]["name"])


@pytest.mark.parametrize("name", ["insert", "stack", "align", "place", "hang"])
def test_pose_predicate_accepts_the_goal_and_rejects_a_miss(name):
    task = conf.load("task", name)
    w = SimWorld(task)
    T_goal = target_pose(task) @ goal_pose(task)
    w.set_pose("grasp", se3.trans(z=0.002) @ T_goal)
    ok, err = success(task, w, settle=1.5)
    assert ok, err
    w.set_pose("grasp", target_pose(task) @ se3.trans(x=0.25) @ goal_pose(task))  # in front, not there
    ok, err = success(task, w, settle=1.5)
    assert not ok
    w.close()


def test_slide_in_is_one_straight_line():
    task = conf.load("task", "insert")
    f = final_motion(task)
    a, b = via_pose(task)[:3, 3], goal_pose(task)[:3, 3]
    for u in np.linspace(0, 1, 9):
        p = f(u)[:3, 3]
        assert np.linalg.norm(np.cross(p - a, b - a)) < 1e-9  # on the segment's line
        assert np.allclose(f(u)[:3, :3], goal_pose(task)[:3, :3])


def test_book_and_hanger_slide_in_without_touching_the_target():
    for name in ("insert", "hang"):
        task = conf.load("task", name)
        w = SimWorld(task)
        f = final_motion(task)
        for u in np.linspace(0, 1, 21):
            w.set_pose("grasp", target_pose(task) @ f(u))
            assert not w.contacts(), (name, u, w.contacts())
        w.close()


def test_hang_goal_puts_the_hook_over_the_rail():
    task = conf.load("task", "hang")
    rail_top = task["target"]["dims"]["height"] + task["target"]["dims"]["bar"] / 2
    seat = hook_seat(task["grasp"])  # the point under the hook's top bar
    p = (goal_pose(task) @ np.append(seat, 1.0))[:3]
    assert p[1] == pytest.approx(0.0, abs=1e-6)  # over the rail's axis
    assert 0.0 < p[2] - rail_top < 0.02  # just above it: released, it drops onto the rail
    assert -task["target"]["dims"]["rail"] / 2 < p[0] < task["target"]["dims"]["rail"] / 2


def test_tilt_turns_about_one_fixed_axis():
    task = conf.load("task", "pour")
    fa = task["final_action"]
    f = final_motion(task)
    pivot = np.append(fa["pivot"], 1.0)
    via = via_pose(task)
    assert np.degrees(np.arccos(np.clip(via[2, 2], -1, 1))) < 0.01  # upright before the pour
    for u in np.linspace(0, 1, 7):
        T = f(u)
        assert np.allclose(T @ pivot, via @ pivot, atol=1e-9)  # the pivot stays put
        axis = T[:3, :3] @ np.asarray(fa["axis"])
        assert np.allclose(axis, via[:3, :3] @ np.asarray(fa["axis"]), atol=1e-9)  # about one axis
    assert np.allclose(f(1.0), goal_pose(task), atol=1e-9)


def test_water_fills_the_pitcher_and_counts_in_the_cup():
    task = conf.load("task", "pour")
    w = SimWorld(task, particles=True)
    assert w.n_particles == task["particles"]["count"]
    w.set_pose("grasp", sample_scenes(task, 1)[0])
    w.fill_particles()
    w.settle(0.5)
    T = w.pose("grasp")
    in_pitcher = inside(task["grasp"], (w.particle_positions() - T[:3, 3]) @ T[:3, :3])
    assert in_pitcher.all()
    ok, err = success(task, w)
    assert not ok and err["particles_inside"] == 0.0
    # the same particles dropped into the cup
    T_cup = w.pose("target")
    for k, qa in enumerate(w._particle_qadr):
        a = 2 * np.pi * k / w.n_particles
        w.data.qpos[qa:qa + 3] = (T_cup @ np.array([0.015 * np.cos(a), 0.015 * np.sin(a), 0.02 + 0.015 * (k % 3), 1.0]))[:3]
    ok, err = success(task, w, settle=1.0)
    assert ok and err["particles_inside"] == 1.0
    with pytest.raises(ValueError, match="particles"):
        success(task, SimWorld(task))  # a world built without the water cannot judge a pour


def test_vessel_cavity():
    cup = {"type": "teacup", "dims": {"radius": 0.045, "height": 0.06, "wall": 0.005}}
    pts = np.array([[0.0, 0.0, 0.03], [0.039, 0.0, 0.03], [0.05, 0.0, 0.03], [0.0, 0.0, 0.07]])
    assert inside(cup, pts).tolist() == [True, True, False, False]
    with pytest.raises(ValueError, match="cavity"):
        inside({"type": "book"}, pts)


def test_prompter_reads_a_substance_as_its_vessel():
    from plugins.prompter.template import _VESSELS, parse_base_prompt

    assert parse_base_prompt("Pour water into the teacup")["grasp"] == "water"
    assert _VESSELS["water"] == "pitcher"


def test_prompter_errors_are_input_errors_naming_the_stage():
    from plugins.prompter.template import PromptError, TemplatePrompter, parse_base_prompt
    from registry.options import InputError

    assert issubclass(PromptError, InputError)
    with pytest.raises(InputError, match="^prompter: cannot read"):
        parse_base_prompt("hello")
    with pytest.raises(InputError, match="^prompter: cannot tell the colours"):
        TemplatePrompter().expand("place the mug on the coaster", [])
