"""registry/symmetry.py: round objects are found round from their mesh alone, and their arbitrary turn
about the axis is taken out of a track, so the demos, the filter and the rollout see one pose."""
import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from plugins.filter.trajectory import TrajectoryFilter
from plugins.sim import objects
from registry import se3, symmetry
from registry.artifacts import Demo, Mesh, PoseTrack, Prompts
from tests.perception.conftest import load_task


def library(task: str, role: str) -> Mesh:
    m = objects.mesh(load_task(task)[role])
    return Mesh(name=role, vertices=np.asarray(m.vertices, float), faces=np.asarray(m.faces, np.int64))


@pytest.mark.parametrize("task,role", [("stack", "grasp"), ("stack", "target"), ("pour", "grasp")])
def test_round_objects_have_their_axis_found(task, role):
    axis = symmetry.find_axis(library(task, role).vertices, library(task, role).faces)
    assert axis is not None
    assert abs(axis.direction[2]) > 0.99  # the library's round objects stand on their z axis
    assert np.linalg.norm(axis.point[:2]) < 0.003


@pytest.mark.parametrize("task,role", [("place", "grasp"), ("pour", "target"), ("hang", "grasp"),
                                       ("insert", "grasp"), ("insert", "target")])
def test_objects_with_a_handle_or_corners_have_none(task, role):
    m = library(task, role)
    assert symmetry.find_axis(m.vertices, m.faces) is None


def test_a_spin_about_the_axis_is_taken_out_and_the_surface_stays():
    bowl = library("stack", "grasp")
    axis = symmetry.axis_of(bowl)
    rng = np.random.default_rng(0)
    base = se3.make(Rotation.from_euler("xy", [20, -10], degrees=True), [0.1, 0.0, 0.05])
    spun = []
    for theta in rng.uniform(-np.pi, np.pi, 6):  # the same physical pose, written with six turns
        S = np.eye(4)
        S[:3, :3] = symmetry.rodrigues(axis.direction, theta)
        S[:3, 3] = axis.point - S[:3, :3] @ axis.point
        spun.append(base @ S)
    canon = symmetry.canonical(np.stack(spun), axis)
    for C in canon[1:]:
        dt, dr = se3.distance(C, canon[0])
        assert dt < 1e-9 and dr < 1e-9
    surface = bowl.to_trimesh().sample(20000, seed=np.random.default_rng(0))
    for T, C in zip(spun, canon):  # the same surface
        d = cKDTree(se3.apply(T, surface)).query(se3.apply(C, surface[::50]))[0]
        assert d.mean() < 0.001 and d.max() < 0.003  # the axis is found to within a fraction of a degree


def _demo_track(T):
    n = len(T)
    track = PoseTrack(32, {"g": T, "t": np.tile(np.eye(4), (n, 1, 1))}, {"g": np.ones(n, bool), "t": np.ones(n, bool)})
    return Demo(scene=0, fps=32, T_target_grasp=T), track


def _spinning(n: int, spin_deg: float, axis=(0, 0, 1.0)) -> np.ndarray:
    """A slide along x whose pose flips by ``spin_deg`` about ``axis`` every other frame."""
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.linspace(0.6, 0.3, n)  # well clear of the target at the origin
    R = Rotation.from_rotvec(np.radians(spin_deg) * np.asarray(axis)).as_matrix()
    T[1::2, :3, :3] = R
    return T


def test_the_filter_keeps_a_bowl_whose_track_flips_about_its_axis_but_not_a_hanger_that_turns():
    prompts = Prompts("", "", grasp="g", target="t")
    flt = TrajectoryFilter()
    target = library("stack", "target")
    bowl = dataclass_replace(library("stack", "grasp"), "g")
    hanger = dataclass_replace(library("hang", "grasp"), "g")
    d, t = _demo_track(_spinning(60, 40.0))
    kept = flt.judge([d] * 3, [t] * 3, prompts, {}, {"g": bowl, "t": dataclass_replace(target, "t")})
    assert kept.keep == [True] * 3, kept.reasons
    rejected = flt.judge([d] * 3, [t] * 3, prompts, {}, {"g": hanger, "t": dataclass_replace(target, "t")})
    assert not any(rejected.keep) and "turns 40 deg" in rejected.reasons[0]


def dataclass_replace(mesh: Mesh, name: str) -> Mesh:
    import dataclasses

    return dataclasses.replace(mesh, name=name)
