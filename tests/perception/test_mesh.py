"""mesh=stereo against the library meshes: Chamfer distance, volume, extents, watertightness."""
import numpy as np
import pytest

from plugins.mesh.stereo import MeshError, StereoMesh
from plugins.segmenter.color import ColorSegmenter
from plugins.sim.metrics import mesh_quality
from plugins.sim.replay import mesh_offset
from plugins.tracker.icp import IcpTracker
from registry import se3
from registry.artifacts import Masks

# (task, Chamfer bound in metres): the mug and the coffee machine (mirror-symmetric, seen from the
# side), the hanger (flat: the mirror is refused and the view's solid is kept) and the rack
BOUNDS = [("place", 0.011), ("hang", 0.009)]
# mesh=rgbd, on the box-like and C-shaped targets whose stereo mesh was 2 to 5 cm off before the solid
# reached behind every seen point and a refused mirror bounded it by a thickness
RGBD_BOUNDS = [("insert", 0.009), ("place", 0.009), ("hang", 0.006)]


def stereo_meshes(cap, prompts):
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    meshes = {n: StereoMesh().reconstruct(cap, masks, n) for n in prompts.objects}
    for m in meshes.values():
        m.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    return meshes, masks


@pytest.mark.parametrize("task_name,bound", BOUNDS)
def test_stereo_meshes_are_metric_and_closed(scene_of, task_name, bound):
    task, cap, prompts, _ = scene_of(task_name)
    meshes, _ = stereo_meshes(cap, prompts)
    q = mesh_quality(meshes, {})
    assert q["mesh_watertight"] == 1.0
    assert q["mesh_chamfer_m"] < bound and q["mesh_extent_err"] < 0.35, q
    for m in meshes.values():  # the mesh frame stands on the table: its z is the world's up
        up = (cap.camera.T_world_cam @ m.T_cam_mesh)[:3, 2]
        assert up[2] > 0.995, up


def test_the_tracker_finds_a_stereo_mesh_where_the_capture_saw_it(scene_of):
    """Registered on the RGB-D image of the stereo scene, the reconstructed mug lands on its reference
    pose, and the mesh's truth offset maps it onto the true object. (The coffee machine's mesh, half
    hidden inside its C shape, stays below the tracker's confidence threshold: a known weakness.)"""
    task, cap, prompts, _ = scene_of("place")
    meshes, masks = stereo_meshes(cap, prompts)
    depth = cap.scenes[cap.stereo_scene].depth
    for name, mesh in list(meshes.items())[:1]:
        T, conf, ok = IcpTracker().follow(mesh, cap.camera).first(depth, masks.of(name)[0])
        assert ok and conf > 0.55, (name, conf)
        dt, dr = se3.distance(T, mesh.T_cam_mesh)
        assert dt < 0.01 and np.degrees(dr) < 5.0, (name, dt, np.degrees(dr))
        assert mesh_offset(mesh) is not None


def test_a_hidden_object_is_a_clear_error(scene_of):
    task, cap, prompts, _ = scene_of("place")
    empty = Masks(labels=prompts.objects, index=np.zeros((1,) + cap.stereo.left.shape[:2], np.uint8))
    with pytest.raises(MeshError, match="purple mug"):
        StereoMesh().reconstruct(cap, empty, prompts.grasp)


def test_rgbd_meshes_register_where_the_capture_saw_them_both_objects(scene_of):
    """mesh=rgbd: the seen surface from the camera's depth, not from matching a textureless face; the
    coffee machine too (its stereo mesh stays under the confidence threshold) registers at its reference
    pose, above the tracker's threshold."""
    from plugins.mesh.rgbd import RgbdMesh

    task, cap, prompts, _ = scene_of("place")
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    depth = cap.scenes[cap.stereo_scene].depth
    tracker = IcpTracker()
    for name in prompts.objects:
        mesh = RgbdMesh().reconstruct(cap, masks, name)
        mesh.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
        assert mesh_quality({name: mesh}, {})["mesh_watertight"] == 1.0
        T, conf, ok = tracker.follow(mesh, cap.camera).first(depth, masks.of(name)[0])
        assert ok and conf > tracker.opts.min_confidence, (name, conf)
        dt, dr = se3.distance(T, mesh.T_cam_mesh)
        assert dt < 0.01 and np.degrees(dr) < 5.0, (name, dt, np.degrees(dr))


@pytest.mark.parametrize("task_name,bound", RGBD_BOUNDS)
def test_rgbd_meshes_are_metric_and_closed(scene_of, task_name, bound):
    from plugins.mesh.rgbd import RgbdMesh

    task, cap, prompts, _ = scene_of(task_name)
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    meshes = {n: RgbdMesh().reconstruct(cap, masks, n) for n in prompts.objects}
    for m in meshes.values():
        m.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    q = mesh_quality(meshes, {})
    assert q["mesh_watertight"] == 1.0 and q["mesh_chamfer_m"] < bound, q
    # the view's shadow is not solid: a refused mirror's solid stands on the footprint seen from above
    # (the mug and the hanger came out 99% and 69% too large before; the machine's C stays hard: 53%)
    assert q["mesh_volume_err"] < 0.4, q


def test_a_hand_can_take_the_reconstructed_hanger_by_its_bar(scene_of):
    """The flat hanger's trouser bar, seen from a slant, keeps two parallel faces 12 mm apart: antipodal
    grasps from above are found on it as on the library mesh (6 were left when the shadow was solid)."""
    from plugins.grasp.antipodal import AntipodalGrasp
    from plugins.mesh.rgbd import RgbdMesh
    from registry.artifacts import GripperSpec
    from tests.robot._scene import robot_options

    task, cap, prompts, lib = scene_of("hang")
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    g = robot_options("ur5")["gripper"]
    hand = GripperSpec(spheres=np.asarray(g["spheres"], float).reshape(-1, 4),
                       max_opening=float(g["max_opening"]), min_width=float(g["min_width"]))
    T_world_obj = se3.trans(0.45, -0.2, 0.0)
    counts = {}
    for tag, mesh in (("lib", lib[prompts.grasp]), ("rgbd", RgbdMesh().reconstruct(cap, masks, prompts.grasp))):
        planner = AntipodalGrasp()
        planner.propose(mesh, T_world_obj, None, np.eye(4), np.zeros((0, 4, 4)), hand)
        counts[tag] = planner.last_stats["object"]
    assert counts["rgbd"] >= 0.3 * counts["lib"], counts


def test_a_low_object_is_solid_under_its_seen_top_and_an_open_one_stays_hollow(scene_of):
    """insert's book stands edge-on to the slanted view: its mirror is refused, and a 4 cm shell behind
    the seen face held only half of it (47% off). Solid under its seen top down to the table, it is
    whole; stack's bowls, whose rims ring an inside the view does not show, stay open (solid under
    their seen tops, or with no bound behind the seen surface, the blue one came out 45% too large)."""
    from plugins.mesh.rgbd import RgbdMesh

    errors = {}
    for task_name in ("insert", "stack"):
        task, cap, prompts, _ = scene_of(task_name)
        masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
        for n in prompts.objects:
            mesh = RgbdMesh().reconstruct(cap, masks, n)
            mesh.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
            errors[n] = mesh_quality({n: mesh}, {})["mesh_volume_err"]
    assert errors["green book"] < 0.1, errors
    assert max(errors.values()) < 0.3, errors


def test_a_round_jug_is_completed_about_its_axis(scene_of):
    """The mirror through the silhouette's edge points sat 1.5 cm in front of a round body's axis: the
    pitcher came out 4.5 cm deep for its 6 cm, so its mesh had no axis of symmetry and its tracked turn
    about it was noise in every demonstration. Through the centre of its slices' circles it is as deep
    as it is wide, and symmetric."""
    from plugins.mesh.rgbd import RgbdMesh
    from registry import symmetry

    task, cap, prompts, _ = scene_of("pour")
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    jug = RgbdMesh().reconstruct(cap, masks, prompts.grasp)
    jug.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    depth_x, width_y = jug.to_trimesh().extents[:2]
    assert abs(depth_x / width_y - 1) < 0.1, (depth_x, width_y)
    assert symmetry.find_axis(jug.vertices, jug.faces) is not None
    assert mesh_quality({jug.name: jug}, {})["mesh_chamfer_m"] < 0.0045


@pytest.mark.parametrize("task_name", ["place", "align"])
def test_a_mug_seen_with_its_handle_in_profile_has_its_whole_body(scene_of, task_name):
    """A handle in profile spoils too many slices for a body of revolution, and the mirror through the
    silhouette's edges (one of them the handle's) cut the seen inner back wall away: the mug's far side
    was a 4 cm shell behind its near one, 1.5 cm deep below the handle for its 6.4 cm (and the rollout's
    tracker fitted it to the camera's mask better upside down). Its body, mirrored through the axis of
    its slices' circles, is as deep as it is wide at every height."""
    from plugins.mesh import round_body
    from plugins.mesh.rgbd import RgbdMesh

    task, cap, prompts, _ = scene_of(task_name)
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    plugin = RgbdMesh()
    K = np.asarray(cap.camera.K, float)
    mug = plugin.reconstruct(cap, masks, prompts.grasp)
    pts = se3.apply(se3.inv(mug.T_cam_mesh), plugin.observed_points(cap, masks.of(prompts.grasp, 0), K, prompts.grasp))
    assert round_body.round_axis_x(pts) is None  # the case in question: not a body of revolution, for its handle
    tm = mug.to_trimesh()
    for z in np.arange(0.01, 0.09, 0.01):  # along the view, through the axis
        cut = tm.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0]).vertices
        depth = np.ptp(cut[np.abs(cut[:, 1]) < 0.01, 0])
        assert abs(depth / (2 * task["grasp"]["dims"]["radius"]) - 1) < 0.1, (z, depth)
    mug.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    assert mesh_quality({mug.name: mug}, {})["mesh_chamfer_m"] < 0.0038


def test_a_round_body_without_a_handle_keeps_the_mirror_of_its_rim(scene_of):
    """Only a body beside a handle is mirrored through its circles' axis. Stack's flared blue bowl, which
    ``round_axis_x`` refuses too, came out closer so (Chamfer 6.0 -> 4.3 mm), but its track as a still
    target then wandered 2.5-3.3 cm and stack's filter kept none of its demos; the mug's handle counts."""
    from plugins.mesh import round_body
    from plugins.mesh.rgbd import RgbdMesh

    seen = {}
    for task_name, which in (("stack", "target"), ("place", "grasp")):
        task, cap, prompts, _ = scene_of(task_name)
        name = getattr(prompts, which)
        masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
        plugin = RgbdMesh()
        mesh = plugin.reconstruct(cap, masks, name)
        pts = se3.apply(se3.inv(mesh.T_cam_mesh), plugin.observed_points(
            cap, masks.of(name, 0), np.asarray(cap.camera.K, float), name))
        body = round_body.body_circles(pts)
        seen[task_name] = (round_body.round_axis_x(pts), body is not None and body.holds(pts))
    assert seen["stack"] == (None, False) and seen["place"] == (None, True), seen


@pytest.mark.parametrize("task_name", ["place", "align"])
def test_a_mug_mesh_has_its_origin_on_the_mug_axis_not_pulled_aside_by_its_handle(scene_of, task_name):
    """Seen with its handle in profile, the footprint's centre is 1.7 cm off the mug's axis; on the axis,
    a wrong turn of the mug about it moves no believed centre."""
    task, cap, prompts, _ = scene_of(task_name)
    mesh = stereo_meshes(cap, prompts)[0][prompts.grasp]
    extent = np.ptp(mesh.vertices, axis=0)
    assert extent[:2].max() > 0.09, extent  # the handle is in the mesh: the case in question
    T_obj_mesh = mesh_offset(mesh)
    axis_in_mesh = -(T_obj_mesh[:3, :3].T @ T_obj_mesh[:3, 3])
    assert np.linalg.norm(axis_in_mesh[:2]) < 0.006, axis_in_mesh
