"""tracker=icp against the simulator's truth: registration from nothing, tracking through a video,
loss and recovery."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from plugins.depth.sim import SimDepth
from plugins.segmenter.sim import truth_masks
from plugins.sim.metrics import add_adds, track_quality
from plugins.tracker.icp import IcpTracker
from plugins.video.sim import SimVideo
from registry import se3
from registry.artifacts import DepthVideo, Mesh, Video


def true_pose(cap, role: str, scene: int) -> np.ndarray:
    T_world = cap.truth["T_world_grasp"][scene] if role == "grasp" else cap.truth["T_world_target"]
    return se3.inv(cap.camera.T_world_cam) @ np.asarray(T_world)


@pytest.mark.parametrize("task_name", ["place", "insert"])
def test_registration_from_nothing(scene_of, task_name):
    """Every object of every captured scene is found from its mask and depth alone. Where the object
    sits as in its reference pose (the target; the grasped object in the stereo scene), the box-shaped
    book and shelf, which two turns fit equally, come out in the true turn, not its twin."""
    task, cap, prompts, meshes = scene_of(task_name)
    for scene in range(len(cap.scenes)):
        still = Video(frames=cap.scenes[scene].rgb[None], fps=1.0, scene=scene, truth=cap.truth)
        masks = truth_masks(still, prompts.objects)
        for role, name in zip(("grasp", "target"), prompts.objects):
            T, conf, ok = IcpTracker().follow(meshes[name], cap.camera).first(cap.scenes[scene].depth,
                                                                               masks.of(name)[0])
            gt = true_pose(cap, role, scene)
            add, adds = add_adds(meshes[name].vertices, T[None], gt[None])
            assert ok and conf > 0.8, (scene, name, conf)
            assert adds < 0.008, (scene, name, adds)
            if role == "target" or scene == cap.stereo_scene:
                assert add < 0.01, (scene, name, add)


@pytest.fixture(scope="module")
def place_video(scene_of):
    task, cap, prompts, meshes = scene_of("place")
    video = SimVideo(failure_rate=0.0).generate(cap, 1, prompts, task, seed=3)
    depth = DepthVideo(depth=SimDepth().metric(video), kind="metric")
    return cap, prompts, meshes, video, depth, truth_masks(video, prompts.objects)


def test_tracks_a_video(place_video):
    cap, prompts, meshes, video, depth, masks = place_video
    track = IcpTracker().track(video, depth, masks, meshes, cap.camera)
    track.truth = video.truth
    q = track_quality(track, {"mesh": meshes})
    assert q["track_adds_m"] < 0.006 and q["track_err_m"] < 0.008, q
    for name in prompts.objects:
        assert track.valid[name].all() and track.confidence[name].min() > 0.6


def test_loss_is_detected_and_recovered(place_video):
    """Frames where the mug is not seen (an empty mask) or another object is (the target's mask) are
    invalid; the track recovers on the next good frame by registering again."""
    cap, prompts, meshes, video, depth, masks = place_video
    mug, machine = prompts.objects
    index = masks.index.copy()
    index[30:34][index[30:34] == 1] = 0  # the mug unseen
    index[40:42] = np.where(masks.index[40:42] == 2, 1, 0)  # the machine's pixels labelled as the mug
    broken = type(masks)(labels=masks.labels, index=index)
    track = IcpTracker().track(video, depth, broken, meshes, cap.camera)
    valid = track.valid[mug]
    assert not valid[30:34].any() and not valid[40:42].any()
    assert valid[:30].all() and valid[44:].all()
    gt = se3.inv(cap.camera.T_world_cam)[None] @ video.truth["poses"]["grasp"]
    err = np.linalg.norm(track.poses[mug][44:, :3, 3] - gt[44:, :3, 3], axis=1)
    assert err.max() < 0.02, err.max()


def test_confidence_drops_for_the_wrong_mesh(place_video):
    """A mesh half again too large cannot explain the mug's depth and silhouette: its registration
    scores far lower than the right mesh's."""
    cap, prompts, meshes, video, depth, masks = place_video
    mug = prompts.objects[0]
    big = Mesh(name=mug, vertices=meshes[mug].vertices * 1.5, faces=meshes[mug].faces)
    d, m = depth.depth[0], masks.of(mug)[0]
    scores = []
    for mesh in (meshes[mug], big):
        tracker = IcpTracker().follow(mesh, cap.camera)
        scores.append(tracker.register(tracker.observe(d, m), m, depth=d).score)
    assert scores[0] > 0.75 and scores[1] < scores[0] - 0.2, scores


def test_needs_metric_depth(place_video):
    cap, prompts, meshes, video, depth, masks = place_video
    with pytest.raises(ValueError, match="metric depth"):
        IcpTracker().track(video, DepthVideo(depth=depth.depth, kind="relative_disparity"), masks, meshes,
                           cap.camera)


def test_a_resting_mug_registers_upright_on_its_reconstructed_mesh():
    """The mug's reconstructed mesh is closed (its opening filled), so it fits the depth as well upside
    down; registered from nothing where it rests on the table (the start of every video and episode), it
    comes out standing, in each of eight scenes at random turns, and turned the true way in most."""
    from plugins.capture.sim import SimCapture
    from plugins.mesh.rgbd import RgbdMesh
    from plugins.prompter.template import TemplatePrompter
    from plugins.segmenter.color import ColorSegmenter
    from plugins.sim.metrics import mesh_offset
    from tests.perception.conftest import load_task

    task = load_task("place")
    cap = SimCapture(n_scenes=8).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    masks = ColorSegmenter().segment(cap.stereo_video(), prompts.objects)
    mesh = RgbdMesh().reconstruct(cap, masks, prompts.grasp)
    mesh.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    offset = mesh_offset(mesh)
    up_errs, errs = [], []
    for scene in range(len(cap.scenes)):
        still = Video(frames=cap.scenes[scene].rgb[None], fps=1.0, scene=scene, truth=cap.truth)
        m = ColorSegmenter().segment(still, prompts.objects).of(prompts.grasp)[0]
        T, conf, ok = IcpTracker().follow(mesh, cap.camera).first(cap.scenes[scene].depth, m)
        gt = true_pose(cap, "grasp", scene) @ offset
        assert ok, scene
        up_errs.append(np.degrees(np.arccos(np.clip(T[:3, 2] @ gt[:3, 2], -1, 1))))
        errs.append(np.degrees(se3.distance(T, gt)[1]))
    assert max(up_errs) < 15.0, np.round(up_errs, 1)
    assert np.median(errs) < 20.0, np.round(errs, 1)


def _full_frame_silhouette(model, T, K, shape):
    """The silhouette drawn on the whole frame, one front face at a time (the reference for the window)."""
    import cv2

    verts, faces = model.outline
    v = se3.apply(T, verts)
    uv = np.column_stack([K[0, 0] * v[:, 0] / v[:, 2] + K[0, 2], K[1, 1] * v[:, 1] / v[:, 2] + K[1, 2]])
    tri = uv[faces]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    img = np.zeros(shape, np.uint8)
    for t in np.round(tri[(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > 0] * 4).astype(np.int32):
        cv2.fillConvexPoly(img, t, 1, lineType=cv2.LINE_8, shift=2)
    return img.astype(bool)


def test_the_silhouette_window_is_the_full_frame_silhouette(place_video):
    """Scored within its bounding box only, the silhouette has the same pixels as drawn on the whole
    frame: in view, and cut by each edge of the image."""
    cap, prompts, meshes, video, depth, masks = place_video
    tracker = IcpTracker().follow(meshes[prompts.objects[0]], cap.camera)
    T0 = true_pose(cap, "grasp", 0)
    K, shape = tracker.K, tracker.shape
    x, y, z = T0[:3, 3]
    u, v = K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2]
    H, W = shape
    shifts = [(0, 0), (-u, 0), (W - u, 0), (0, -v), (0, H - v)]  # the origin onto each edge of the image
    for du, dv in shifts:
        dx, dy = du * z / K[0, 0], dv * z / K[1, 1]
        T = T0.copy()
        T[:2, 3] += (dx, dy)
        reference = _full_frame_silhouette(tracker.model, T, K, shape)
        assert reference.sum() > 30, (du, dv)
        assert np.array_equal(tracker.model.silhouette(T, K, shape), reference), (du, dv)
    T = T0.copy()
    T[0, 3] += 2 * W * z / K[0, 0]  # wholly outside
    assert not tracker.model.silhouette(T, K, shape).any()


def _counting_icp(tracker):
    calls = []
    icp = tracker.icp

    def counted(*args, **kwargs):
        calls.append(1)
        return icp(*args, **kwargs)

    tracker.icp = counted
    return calls


def test_equal_icp_stages_run_as_one_call(place_video):
    """Coarse to fine with the last two distances equal: two ICP calls, and a fit as good as the three
    calls one after the other (they differ by the mug's slide about its axis, which the view leaves open)."""
    cap, prompts, meshes, video, depth, masks = place_video
    mug = prompts.objects[0]
    tracker = IcpTracker().follow(meshes[mug], cap.camera)
    d, m = depth.depth[20], masks.of(mug)[20]
    obs = tracker.observe(d, m)
    gt = se3.inv(cap.camera.T_world_cam) @ video.truth["poses"]["grasp"][20]
    start = gt @ se3.make(Rotation.from_euler("x", 4, degrees=True).as_matrix(), [0.01, -0.008, 0.005])
    dists = (0.06, 0.02, 0.02)
    calls = _counting_icp(tracker)
    merged = tracker.refine(obs, start, dists)
    assert len(calls) == 2
    T = start
    for dist in dists:
        T = tracker.icp(obs, T, dist, tracker.o.iterations)
    a, b = tracker.assess(obs, merged, m, d), tracker.assess(obs, T, m, d)
    assert a.agreement > 0.8 and a.agreement >= b.agreement - 0.01, (a.agreement, b.agreement)
    assert se3.distance(merged, gt)[0] < se3.distance(T, gt)[0] + 0.001, (se3.distance(merged, gt), se3.distance(T, gt))


def test_a_bounded_reregistration_skips_the_far_starts_and_finds_the_same_pose(place_video):
    """Back after a loss, only fits within the turn bound of the last pose count: the grid starts whose
    coarse pass ends far beyond it are not refined. The pose found is the unpruned search's, for under
    0.7 of its ICP calls."""
    cap, prompts, meshes, video, depth, masks = place_video
    mug = prompts.objects[0]
    gt = se3.inv(cap.camera.T_world_cam) @ video.truth["poses"]["grasp"][40]
    last = gt @ se3.make(Rotation.from_euler("z", 6, degrees=True).as_matrix(), [0.004, 0.0, 0.0])
    found, counts = [], []
    for reach in (45.0, 180.0):
        tracker = IcpTracker(reach_deg=reach).follow(meshes[mug], cap.camera)
        d, m = depth.depth[40], masks.of(mug)[40]
        calls = _counting_icp(tracker)
        fit = tracker.register(tracker.observe(d, m), m, extra=[last], depth=d, prefer=last[:3, :3],
                               max_turn_deg=20.0)
        found.append(fit.T_cam_obj)
        counts.append(len(calls))
    dt, dr = se3.distance(found[0], found[1])
    assert dt < 1e-3 and np.degrees(dr) < 0.5, (dt, np.degrees(dr))
    assert counts[0] < 0.7 * counts[1], counts  # every start still takes the coarse pass
    _, err = se3.distance(found[0], gt)
    assert np.degrees(err) < 10.0, np.degrees(err)


def test_a_resting_mug_is_registered_turned_the_way_its_handle_shows():
    """Align's green mug at rest in eight scenes at random turns, on its stereo mesh: ICP leaves the turn
    about its axis near where its start put it (the handle is a tenth of the points): 3-19 deg off on
    the whole-bodied mesh (four of eight 30-132 deg off when the mesh's back was a shell); turned by the
    handle's silhouette, each is within 12 deg, and two are 5 deg or more nearer than ICP's. (On the
    machine of stop 40, whose CPU rounds otherwise, ICP alone 1.7-20.5 deg and by the handle 1.5-10.5 deg,
    three 6-10 deg nearer; on the one before, every one by the handle within 10 deg.)"""
    from plugins.capture.sim import SimCapture
    from plugins.mesh.stereo import StereoMesh
    from plugins.prompter.template import TemplatePrompter
    from plugins.segmenter.color import ColorSegmenter
    from plugins.sim.metrics import mesh_offset
    from tests.perception.conftest import load_task

    task = load_task("align")
    cap = SimCapture(n_scenes=8).capture(task)
    prompts = TemplatePrompter().expand(task["prompt"], [s.rgb for s in cap.scenes])
    mesh = StereoMesh().reconstruct(cap, ColorSegmenter().segment(cap.stereo_video(), prompts.objects), prompts.grasp)
    mesh.truth = {**cap.truth, "stereo_scene": cap.stereo_scene}
    offset = mesh_offset(mesh)
    errs = {}
    for px in (12, 0):
        errs[px] = []
        for scene in range(len(cap.scenes)):
            still = Video(frames=cap.scenes[scene].rgb[None], fps=1.0, scene=scene, truth=cap.truth)
            m = ColorSegmenter().segment(still, prompts.objects).of(prompts.grasp)[0]
            T, _, ok = IcpTracker(handle_px=px).follow(mesh, cap.camera).first(cap.scenes[scene].depth, m)
            gt = true_pose(cap, "grasp", scene) @ offset
            assert ok, scene
            errs[px].append(abs(np.degrees(Rotation.from_matrix(gt[:3, :3].T @ T[:3, :3]).as_euler("zyx")[0])))
    handle, icp_only = np.array(errs[12]), np.array(errs[0])
    assert handle.max() < 12.0, np.round(handle, 1)
    assert (handle <= icp_only + 1.0).all() and (icp_only - handle >= 5.0).sum() >= 2, (np.round(icp_only, 1),
                                                                                         np.round(handle, 1))
