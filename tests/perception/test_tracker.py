"""tracker=icp against the simulator's truth: registration from nothing, tracking through a video,
loss and recovery."""
import numpy as np
import pytest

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
