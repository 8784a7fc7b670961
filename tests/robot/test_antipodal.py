"""AntipodalGrasp: antipodal pairs, approach never from below, table and target sphere filters."""
import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from plugins.grasp.antipodal import AntipodalGrasp, SurfaceField, ray_first_hit
from registry import se3
from registry.artifacts import GripperSpec, Mesh
from tests.robot._scene import MUG_R, box_mesh, mug_mesh, robot_options


@pytest.fixture(scope="module")
def gripper():
    g = robot_options("panda")["gripper"]
    return GripperSpec(spheres=np.asarray(g["spheres"]), max_opening=g["max_opening"], min_width=0.0)


def _sphere_centres(T_world_ee, spheres):
    return (T_world_ee[:3, :3] @ spheres[:, :3].T).T + T_world_ee[:3, 3]


def _box_sdf(p, centre, half):
    q = np.abs(p - centre) - half
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


def test_ray_and_field_helpers():
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    t, f = ray_first_hit(box, np.array([[-1.0, 0, 0], [0, 0, 0]]), np.array([[1.0, 0, 0], [0, 0, 1.0]]))
    assert t[0] == pytest.approx(0.95) and t[1] == pytest.approx(0.05)
    field = SurfaceField(box)
    d = field.signed_distance(np.array([[0.0, 0, 0], [0.2, 0, 0]]))
    assert d[0] < 0 and d[1] == pytest.approx(0.15, abs=3e-3)


def test_grasps_are_antipodal_and_from_above(gripper):
    T_wo = se3.trans(0.5, -0.1, 0.0) @ se3.rot("z", 0.4)
    gp = AntipodalGrasp(n_samples=400, seed=0)
    grasps = gp.propose(mug_mesh(), T_wo, box_mesh([0.1] * 3), se3.trans(3, 3, 0.05), np.tile(T_wo, (5, 1, 1)),
                        gripper)
    assert len(grasps) > 10
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    for g in grasps:
        T = T_wo @ g.T_obj_ee
        assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        assert T[2, 2] <= 1e-9  # approach z never points up
        assert 0.005 < g.width < gripper.max_opening - 0.01 + 1e-9
        c = _sphere_centres(T, gripper.spheres)
        assert np.all(c[:, 2] >= gripper.spheres[:, 3] - 1e-9)  # above the table
    # the best grasp is a top-down grasp across the body (width = the mug's diameter)
    best = T_wo @ grasps[0].T_obj_ee
    assert best[2, 2] < -0.9
    assert grasps[0].width == pytest.approx(2 * MUG_R, abs=0.003)


def test_target_next_to_object_removes_colliding_grasps(gripper):
    T_wo = se3.trans(0.5, -0.1, 0.0)
    half = np.array([0.03, 0.06, 0.06])
    centre = np.array([0.5 + MUG_R + 0.02 + half[0], -0.1, half[2]])  # a box 2 cm from the mug's +x side
    target = box_mesh(2 * half)
    T_wt = se3.trans(*centre)
    # final poses: the planned object path ends next to the box (here: where it stands, and nudged)
    finals = np.stack([se3.trans(0.0, 0.0, dz) @ T_wo for dz in (0.0, 0.005, 0.01, 0.015, 0.02)])
    gp = AntipodalGrasp(n_samples=400, seed=0, max_grasps=10_000)
    free = gp.propose(mug_mesh(), T_wo, target, se3.trans(3, 3, 0.05), finals, gripper)
    near = gp.propose(mug_mesh(), T_wo, target, T_wt, finals, gripper)
    assert 0 < len(near) < len(free)

    def collides(g):
        for T_o in finals:
            c = _sphere_centres(T_o @ g.T_obj_ee, gripper.spheres)
            if np.any(_box_sdf(c, centre, half) < gripper.spheres[:, 3] - 0.003):
                return True
        return False

    n_coll_free = sum(collides(g) for g in free)
    assert n_coll_free > 0  # without the target, some grasps would put a finger into the box
    assert not any(collides(g) for g in near)  # all of those are removed
    # in particular no top-down grasp closes along world x (a finger would enter the box)
    for g in near:
        T = T_wo @ g.T_obj_ee
        if T[2, 2] < -0.9:
            assert abs(T[0, 1]) < 0.9


def test_empty_when_nothing_fits(gripper):
    big = trimesh.creation.box([0.3, 0.3, 0.3])
    from registry.artifacts import Mesh

    gp = AntipodalGrasp()
    T = se3.trans(0.5, 0, 0.15)
    assert gp.propose(Mesh("big", big.vertices, big.faces), T, box_mesh([0.1] * 3), se3.trans(3, 3, 0),
                      np.tile(T, (5, 1, 1)), gripper) == []


def _mug_with_handle_arms():
    """``mug_mesh`` with the arms joining its handle to the body, and points on the handle's surface."""
    m = mug_mesh()
    parts = []
    for pos, size in (([MUG_R + 0.025, 0, 0.045], [0.008, 0.01, 0.05]), ([MUG_R + 0.0125, 0, 0.07], [0.025, 0.01, 0.008]),
                      ([MUG_R + 0.0125, 0, 0.02], [0.025, 0.01, 0.008])):
        part = trimesh.creation.box(size)
        part.apply_translation(pos)
        parts.append(part)
    both = trimesh.util.concatenate([trimesh.Trimesh(m.vertices, m.faces)] + parts[1:])
    pts = np.vstack([trimesh.sample.sample_surface(p, 3000, seed=0)[0] for p in parts])
    return Mesh("purple mug", both.vertices, both.faces), pts[pts[:, 0] > MUG_R + 0.002]


def test_the_ur5s_padding_keeps_its_open_hand_off_a_mugs_handle():
    """The tracked mug is a few mm off: a ur5 finger planned to pass its handle by 0.5 mm tipped it over
    (place). With the hand's 5 mm of padding no sphere of an open hand around the body (the handle outside
    its jaw) comes within 4 mm of the handle."""
    g = robot_options("ur5")["gripper"]
    mug, handle = _mug_with_handle_arms()
    T_wo = se3.trans(0.5, -0.1, 0.0)
    tree = cKDTree(handle + T_wo[:3, 3])

    def gaps(padding):
        spec = GripperSpec(spheres=np.asarray(g["spheres"]), max_opening=g["max_opening"], min_width=0.0,
                           padding=padding)
        grasps = AntipodalGrasp(n_samples=600, seed=0, max_grasps=100_000).propose(
            mug, T_wo, None, np.eye(4), np.zeros((0, 4, 4)), spec)
        out = []
        for gr in (gr for gr in grasps if abs(gr.width - 2 * MUG_R) < 0.004):  # across the body
            d, _ = tree.query(_sphere_centres(T_wo @ gr.T_obj_ee, spec.spheres))
            out.append(float((d - spec.spheres[:, 3]).min()))
        return np.array(out)

    tight, padded = gaps(0.0), gaps(g["padding"])
    assert (tight < 0.004).sum() > 10  # without it, many open hands pass the handle closer
    assert len(padded) > 0.5 * len(tight) and padded.min() >= 0.004
