import numpy as np
import pytest

from plugins.sim import objects
from plugins.sim.primitives import COLORS, rgba
from plugins.sim.scenes import sample_scenes
from plugins.sim.success import success
from plugins.sim.task import goal_pose, target_pose
from plugins.sim.world import SimWorld
from registry import se3


@pytest.fixture(scope="module")
def world(task):
    w = SimWorld(task)
    yield w
    w.close()


def tilt_deg(T):
    return float(np.degrees(np.arccos(np.clip(T[2, 2], -1, 1))))


def test_object_library_is_convex_parts(task):
    mug = objects.parts(task["grasp"])
    assert len(mug) >= 12 + 1 + 3
    assert {p.kind for p in mug} <= {"box", "cylinder"}
    m = objects.mesh(task["grasp"])
    lo, hi = m.bounds
    assert hi[2] == pytest.approx(task["grasp"]["dims"]["height"])
    assert lo[2] == pytest.approx(0.0)
    assert hi[0] > task["grasp"]["dims"]["radius"] + 0.02  # handle along +x
    cm = objects.mesh(task["target"])
    assert cm.bounds[0, 2] == pytest.approx(0.0) and cm.bounds[1, 2] == pytest.approx(0.30)
    assert np.allclose(rgba("purple")[:3], COLORS["purple"][:3])
    with pytest.raises(ValueError):
        objects.parts({"type": "teapot"})


def test_camera_projection_matches_segmentation_and_depth(world, task):
    T = se3.make(None, [0.5, -0.15, 0.0]) @ se3.rot("z", 0.4)
    world.set_pose("grasp", T)
    world.set_pose("target", target_pose(task))
    cam = world.camera
    assert cam.K.shape == (3, 3) and (cam.width, cam.height) == (640, 480)
    rgbd = world.render()
    seg = world.segmentation()
    assert rgbd.rgb.shape == (480, 640, 3) and rgbd.rgb.dtype == np.uint8
    assert rgbd.depth.dtype == np.float32
    T_cw = se3.inv(cam.T_world_cam)
    # a point on the mug's outer wall facing the camera, half way up
    r, h = task["grasp"]["dims"]["radius"], task["grasp"]["dims"]["height"]
    c = T[:3, 3]
    to_cam = cam.T_world_cam[:2, 3] - c[:2]
    to_cam /= np.linalg.norm(to_cam)
    p = np.array([c[0] + r * to_cam[0], c[1] + r * to_cam[1], h / 2])
    pc = T_cw[:3, :3] @ p + T_cw[:3, 3]
    u, v = (cam.K @ pc)[:2] / pc[2]
    ui, vi = int(round(u)), int(round(v))
    assert seg["grasp"][vi, ui]
    assert abs(rgbd.depth[vi, ui] - pc[2]) < 0.01
    # the projected mesh's bounding box matches the mask's
    for role, Tw in (("grasp", T), ("target", target_pose(task))):
        V = world.mesh(role).vertices
        Pc = (T_cw @ Tw @ np.c_[V, np.ones(len(V))].T)[:3]
        uv = (cam.K @ Pc)[:2] / Pc[2]
        ys, xs = np.nonzero(seg[role])
        assert abs(xs.min() - uv[0].min()) < 2.5 and abs(xs.max() - uv[0].max()) < 2.5
        assert abs(ys.min() - uv[1].min()) < 2.5 and abs(ys.max() - uv[1].max()) < 2.5
    # background: black and invalid depth
    assert rgbd.depth[0, 0] == 0 and rgbd.rgb[0, 0].max() < 10
    # RGB colours read as the task's colours
    mug_px = rgbd.rgb[seg["grasp"]].mean(0)
    assert mug_px[2] > mug_px[1] and mug_px[0] > mug_px[1]  # purple
    m_px = rgbd.rgb[seg["target"]].mean(0)
    assert m_px[2] > 2 * m_px[0]  # blue


def test_stereo_pair(world):
    sp = world.render_stereo(0.12)
    assert sp.left.shape == sp.right.shape == (480, 640, 3) and sp.baseline == 0.12
    assert np.abs(sp.left.astype(int) - sp.right.astype(int)).sum() > 0


def test_object_rests_stably(task):
    w = SimWorld(task)
    for T0 in sample_scenes(task, 3):
        w.set_pose("grasp", T0)
        w.settle(2.0)
        T1 = w.pose("grasp")
        assert np.linalg.norm(T1[:3, 3] - T0[:3, 3]) < 0.002
        assert tilt_deg(T1) < 1.0
        assert max(w.velocity()) < 1e-2


def test_dropped_mug_lands_upright(task):
    w = SimWorld(task)
    T = se3.make(None, [0.5, -0.15, 0.15]) @ se3.rot("x", np.deg2rad(6)) @ se3.rot("z", 1.0)
    w.set_pose("grasp", T)
    w.settle(1.5)
    T1 = w.pose("grasp")
    assert tilt_deg(T1) < 3.0
    assert abs(T1[2, 3]) < 0.003
    assert w.object_height("grasp") == pytest.approx(0.09)


def test_success_predicate(task):
    w = SimWorld(task)
    T_goal = target_pose(task) @ goal_pose(task)
    w.set_pose("grasp", se3.trans(z=0.002) @ T_goal)
    ok, err = success(task, w, settle=1.0)
    assert ok, err
    w.set_pose("grasp", target_pose(task) @ se3.trans(x=0.10) @ goal_pose(task))
    ok, err = success(task, w, settle=1.0)
    assert not ok and err["xy_err"] > 0.05
    lying = target_pose(task) @ se3.trans(0.0, 0.0, 0.015 + 0.033) @ se3.rot("x", np.pi / 2)
    w.set_pose("grasp", lying)
    ok, err = success(task, w, settle=1.0)
    assert not ok and err["tilt_deg"] > 45


def test_scenes_in_region_and_disjoint(task):
    demo = sample_scenes(task, 15, held_out=False)
    held = sample_scenes(task, 15, held_out=True)
    assert len(demo) == len(held) == 15
    reg = task["scenes"]["region"]
    for T in demo + held:
        assert reg["x"][0] <= T[0, 3] <= reg["x"][1] and reg["y"][0] <= T[1, 3] <= reg["y"][1]
        assert T[2, 3] == 0.0 and np.allclose(T[:3, 2], [0, 0, 1])
    d = min(np.linalg.norm(a[:2, 3] - b[:2, 3]) for a in demo for b in held)
    assert d > 1e-3
    # deterministic
    assert np.allclose(np.stack(demo), np.stack(sample_scenes(task, 15)))


def test_world_accepts_task_names(world, task):
    T = world.pose(task["target"]["name"])
    assert np.allclose(T, target_pose(task), atol=1e-9)
    with pytest.raises(KeyError):
        world.pose("teapot")


def test_robot_attached_before_compile(task):
    import mujoco

    class Dummy:
        def attach(self, spec, T_world_base):
            self.T = T_world_base
            b = spec.worldbody.add_body(name="dummy_base", pos=T_world_base[:3, 3])
            b.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.05], pos=[0, 0, 0.05])

    r = Dummy()
    w = SimWorld(task, robot=r, T_world_base=se3.trans(0.0, 0.0, 0.0))
    assert mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_BODY, "dummy_base") >= 0
    assert np.allclose(r.T, np.eye(4))


def test_contacts_lists_penetrating_geom_pairs(task):
    w = SimWorld(task)
    w.set_pose("grasp", se3.trans(0.5, -0.15, -0.005))  # 5 mm into the table
    pairs = w.contacts()
    assert pairs and all("table" in p for p in pairs) and any(n.startswith("grasp/") for p in pairs for n in p)
    w.set_pose("grasp", se3.trans(0.5, -0.15, 0.2))
    assert w.contacts() == []
    w.close()


def test_world_holds_the_loaded_task(task):
    w = SimWorld(task)
    assert w.task["release"] == "open" and w.task["particles"]["count"] == 0 and "rpy" in w.task["goal"]
    assert task.get("release") == "open" and "particles" not in task  # the caller's dict untouched
    w.close()


def test_a_camera_effect_moves_the_view_for_that_render_only(world, task):
    """camera_moves videos: the rendered depth is that of the moved camera (a point's depth changes by
    the camera's shift along its view axis), and the next plain render is the original view again."""
    world.set_pose("target", target_pose(task))
    plain = world.render_depth()
    moved = world.render_depth(effects={"camera": se3.trans(0.0, 0.0, 0.05)})  # 5 cm forward
    both = (plain > 0) & (moved > 0)
    centre = both[200:280, 280:360]
    assert centre.any()
    dz = np.median((plain - moved)[200:280, 280:360][centre])
    assert dz == pytest.approx(0.05, abs=0.01)
    assert np.array_equal(world.render_depth(), plain)


def test_the_stereo_baseline_moves_the_right_camera(world):
    """The right image follows the asked baseline, not the one the world was built with."""
    a, b = world.render_stereo(0.12), world.render_stereo(0.2)
    assert np.array_equal(a.left, b.left)
    assert np.abs(a.right.astype(int) - b.right.astype(int)).mean() > 1.0


@pytest.mark.parametrize("name", ["align", "hang", "insert", "place", "pour", "stack"])
def test_a_free_target_stands_still_where_it_was_set_out(name):
    """The rollout's target is a free body of its mass: at rest it neither slides nor tips."""
    import yaml

    from tests.sim.conftest import ROOT

    task = yaml.safe_load((ROOT / "conf" / "task" / f"{name}.yaml").read_text())
    w = SimWorld(task, free_target=True)
    T0 = w.pose("target")
    w.settle(2.0)
    T1 = w.pose("target")
    assert np.linalg.norm(T1[:2, 3] - T0[:2, 3]) < 1e-3 and tilt_deg(se3.inv(T0) @ T1) < 0.5
    assert w.model.body_mass[w.body_id("target")] == pytest.approx(task["target"]["mass"])
    w.close()


def test_a_knocked_over_target_fails_the_predicate(task):
    """The mug on its goal, the coffee machine tipped 30 deg with it: the pose check alone (relative to
    the target) would pass; the target's own tilt fails it."""
    from plugins.sim.success import knocked_over

    w = SimWorld(task, free_target=True)
    T_goal = target_pose(task) @ goal_pose(task)
    w.set_pose("grasp", se3.trans(z=0.002) @ T_goal)
    ok, err = success(task, w, settle=0.5)
    assert ok and err["target_tilt_deg"] < 1.0, err
    tipped = target_pose(task) @ se3.rot("y", np.radians(30.0))
    w.set_pose("target", tipped)
    w.set_pose("grasp", tipped @ goal_pose(task) @ se3.trans(z=0.002))
    ok, err = success(task, w)
    assert not ok and knocked_over(err) and err["target_tilt_deg"] == pytest.approx(30.0, abs=0.5), err
    w.close()
