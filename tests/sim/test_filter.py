"""filter=trajectory on the sim's failure kinds: what each failed video does is caught from the tracks and
meshes alone, and the good videos are kept (the oracle tracker here; tests/perception covers the real
one)."""
import numpy as np
import pytest

from flows import steps
from plugins.capture.sim import SimCapture
from plugins.filter.trajectory import TrajectoryFilter
from plugins.mesh.sim import SimMesh
from plugins.tracker.sim import SimTracker
from plugins.video.sim import SimVideo
from registry.artifacts import PoseTrack, Prompts

PROMPTS = Prompts(base="Place the mug under the coffee machine", extended="", grasp="purple mug",
                  target="blue coffee machine")
KINDS = ["", "", "", "pass_through", "camera_moves", "target_drift"]


def _track(T, valid):
    return PoseTrack(32, {"g": T.copy(), "t": np.tile(np.eye(4), (len(T), 1, 1))},
                     {"g": valid, "t": np.ones(len(T), bool)})


@pytest.fixture(scope="module")
def judged(task):
    cap = SimCapture(n_scenes=3).capture(task)
    meshes = {n: SimMesh().reconstruct(cap, None, n) for n in (PROMPTS.grasp, PROMPTS.target)}
    tracks, demos = [], []
    for i, kind in enumerate(KINDS):
        video = SimVideo().generate(cap, i % 3, PROMPTS, task, seed=i, failure=kind)
        tracks.append(SimTracker().track(video, None, None, meshes, cap.camera))
        demos.append(steps.make_demo(i % 3, tracks[-1], PROMPTS.grasp, PROMPTS.target, {}))
    # 16 fps without interpolation: a frame's step is twice the filter's 32 fps bound
    return TrajectoryFilter(max_step_m=0.12).judge(demos, tracks, PROMPTS, task, meshes)


def test_good_videos_are_kept(judged):
    assert judged.keep[:3] == [True, True, True], judged.reasons


def test_passing_through_the_target_is_caught_from_the_meshes(judged):
    assert not judged.keep[3] and "overlaps the target" in judged.reasons[3]


def test_a_moving_camera_moves_the_target_in_the_image(judged):
    assert not judged.keep[4] and "target moves" in judged.reasons[4]
    assert not judged.keep[5] and "target moves" in judged.reasons[5]


def test_a_track_lost_at_the_end_is_rejected():
    """A morphed object no longer matches its mesh: the tracker loses it for the rest of the video."""
    n = 100
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.linspace(0.3, 0.0, n)
    valid = np.ones(n, bool)
    valid[-15:] = False  # 85% valid overall: the whole-video bound alone lets it through
    tracks = [_track(T, np.ones(n, bool)) for _ in range(3)] + [_track(T, valid)]
    demos = [steps.make_demo(0, t, "g", "t", {}) for t in tracks]
    v = TrajectoryFilter(min_valid=0.8).judge(demos, tracks, Prompts("", "", grasp="g", target="t"), {}, None)
    assert v.keep == [True, True, True, False] and "last fifth" in v.reasons[3]



def test_the_target_may_shift_only_while_the_object_is_at_it():
    """A target hidden in part by the object arriving at it may be tracked a few cm off: that is not the
    target moving. The same shift while the object is far away is."""
    import trimesh

    from registry.artifacts import Mesh

    box = trimesh.creation.box((0.05, 0.05, 0.05))
    meshes = {n: Mesh(n, np.asarray(box.vertices), np.asarray(box.faces)) for n in ("g", "t")}
    n = 100

    def track(shift_from: int, shift_to: int) -> PoseTrack:
        g = np.tile(np.eye(4), (n, 1, 1))
        g[:, 0, 3] = np.linspace(0.5, 0.05, n)  # arrives against the target in the last frames
        t = np.tile(np.eye(4), (n, 1, 1))
        t[shift_from:shift_to, 1, 3] = 0.04
        return PoseTrack(32, {"g": g, "t": t}, {"g": np.ones(n, bool), "t": np.ones(n, bool)})

    tracks = [track(0, 0), track(0, 0), track(95, n), track(40, 60)]
    demos = [steps.make_demo(0, t, "g", "t", {}) for t in tracks]
    v = TrajectoryFilter().judge(demos, tracks, Prompts("", "", grasp="g", target="t"), {}, meshes)
    assert v.keep == [True, True, True, False] and "target moves" in v.reasons[3], v.reasons


def test_a_track_flipped_over_a_still_target_is_not_the_target_moving():
    """A mug's mesh has its origin at its base: a track flipped upside down over the still mug (align's
    blue mug, hidden behind the green one carried past it) moves the origin by the mug's height and the
    body not at all. The body moved by as much is the target moving."""
    import trimesh

    from registry.artifacts import Mesh

    mug = trimesh.creation.cylinder(radius=0.03, height=0.09)
    mug.apply_translation((0, 0, 0.045))  # origin at the base
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    meshes = {"g": Mesh("g", np.asarray(box.vertices), np.asarray(box.faces)),
              "t": Mesh("t", np.asarray(mug.vertices), np.asarray(mug.faces))}
    n = 100
    g = np.tile(np.eye(4), (n, 1, 1))
    g[:, 0, 3] = np.linspace(0.5, 0.2, n)  # far from the target throughout

    def track(t_from: np.ndarray) -> PoseTrack:
        t = np.tile(np.eye(4), (n, 1, 1))
        t[50:] = t_from
        return PoseTrack(32, {"g": g.copy(), "t": t}, {"g": np.ones(n, bool), "t": np.ones(n, bool)})

    flipped = np.eye(4)
    flipped[:3, :3] = np.diag([1.0, -1.0, -1.0])  # upside down about x ...
    flipped[2, 3] = 0.09  # ... about the body's centre: the origin 9 cm up
    lifted = np.eye(4)
    lifted[2, 3] = 0.09
    tracks = [track(np.eye(4)), track(np.eye(4)), track(flipped), track(lifted)]
    demos = [steps.make_demo(0, t, "g", "t", {}) for t in tracks]
    v = TrajectoryFilter().judge(demos, tracks, Prompts("", "", grasp="g", target="t"), {}, meshes)
    assert v.keep == [True, True, True, False] and "target moves 9.0 cm" in v.reasons[3], v.reasons


def test_a_task_may_ask_its_demos_to_end_closer_together():
    """2 cm from where the others end passes the filter's 3 cm; align's rim leaves 1.5 cm, and its task
    says so (``demo_tol_m``)."""
    n = 60
    ends = [0.0, 0.002, -0.002, 0.02]
    tracks = []
    for e in ends:
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, 0, 3] = np.linspace(0.3, e, n)
        tracks.append(_track(T, np.ones(n, bool)))
    demos = [steps.make_demo(0, t, "g", "t", {}) for t in tracks]
    prompts = Prompts("", "", grasp="g", target="t")
    assert TrajectoryFilter().judge(demos, tracks, prompts, {}, None).keep == [True] * 4
    v = TrajectoryFilter().judge(demos, tracks, prompts, {"demo_tol_m": 0.015}, None)
    assert v.keep == [True, True, True, False] and "2.0 cm from the consensus" in v.reasons[3], v.reasons


def test_a_stretch_the_tracker_lost_is_not_a_jump_but_a_teleport_is():
    """A demo keeps the frames where both objects are tracked: after 20 lost frames the object is 20 cm
    on, which is 1 cm per frame, not a jump. The same 20 cm between two tracked frames is one."""
    n = 120
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.linspace(0.6, 0.0, n)  # 5 mm per frame
    lost = np.ones(n, bool)
    lost[40:60] = False
    teleport = T.copy()
    teleport[60:, 0, 3] -= 0.2
    tracks = [_track(T, np.ones(n, bool)), _track(T, np.ones(n, bool)), _track(T, lost), _track(teleport, np.ones(n, bool))]
    demos = [steps.make_demo(0, t, "g", "t", {}) for t in tracks]
    v = TrajectoryFilter(min_valid=0.8, final_tol_m=0.5).judge(demos, tracks, Prompts("", "", grasp="g", target="t"), {}, None)
    assert v.keep == [True, True, True, False] and "jumps 20.5 cm" in v.reasons[3], v.reasons
