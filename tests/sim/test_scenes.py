"""Initial scenes: the demo scenes are the ones drawn before the held-out seeds were reworked (cached
demos stay valid); another evaluation seed draws another set; scene i does not depend on how many."""
import numpy as np
import pytest

import conf
from plugins.sim.scenes import footprint_clearance, sample_scenes

# (x, y, yaw) of demo scenes 0, 7 and 19, drawn by the function before its rework
PINNED = {
    "place": [[0.532870804957, -0.246042657247, -2.884148406715], [0.40982798636, -0.165875117061, 0.924818975438],
              [0.571117824869, -0.253871558201, -2.814733175865]],
    "pour": [[0.507392337464, -0.246042657247, 2.180214948532], [0.4048566553, -0.165875117061, -2.833311594138],
             [0.539264854057, -0.253871558201, 2.203353412949]],
    "hang": [[0.456435402479, -0.247625594348, -0.550831771277], [0.462613607669, -0.233329429123, -0.437884193973],
             [0.431027434982, -0.205574385758, 0.594115806282]],
    "align": [[0.532870804957, -0.240646922972, -2.884148406715], [0.40982798636, -0.152462628767, 0.924818975438],
              [0.571117824869, -0.249258714021, -2.814733175865]],
}


def xyyaw(T):
    return [T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])]


@pytest.mark.parametrize("name", sorted(PINNED))
def test_demo_scenes_unchanged(name):
    task = conf.load("task", name)
    demo = sample_scenes(task, 20)
    got = [xyyaw(demo[i]) for i in (0, 7, 19)]
    assert np.allclose(got, PINNED[name], atol=1e-11, rtol=0)
    assert np.array_equal(np.stack(sample_scenes(task, 8)), np.stack(demo[:8]))


@pytest.mark.parametrize("held_out", [True, False])
def test_scene_i_does_not_depend_on_n(held_out):
    task = conf.load("task", "place")
    for seed in ([0, 1, 5] if held_out else [1, 2]):
        long = sample_scenes(task, 20, held_out=held_out, seed=seed)
        short = sample_scenes(task, 8, held_out=held_out, seed=seed)
        assert np.array_equal(np.stack(long[:8]), np.stack(short))
        assert np.array_equal(long[7], sample_scenes(task, 8, held_out=held_out, seed=seed)[7])


def test_another_seed_draws_other_scenes():
    task = conf.load("task", "place")
    sets = {s: np.stack(sample_scenes(task, 20, held_out=True, seed=s)) for s in (0, 1, 2)}
    demo = np.stack(sample_scenes(task, 20))
    for a in sets:
        d = np.linalg.norm(sets[a][:, None, :2, 3] - demo[None, :, :2, 3], axis=-1)
        assert d.min() > 1e-6  # never a demo scene
        for b in sets:
            if a < b:
                d = np.linalg.norm(sets[a][:, None, :2, 3] - sets[b][None, :, :2, 3], axis=-1)
                assert d.min() > 1e-6, (a, b)  # no scene shared between seeds (seed 1 is no offset of seed 0)
    # deterministic
    assert np.array_equal(sets[1], np.stack(sample_scenes(task, 20, held_out=True, seed=1)))


@pytest.mark.parametrize("held_out,seed", [(False, 0), (True, 0), (True, 3)])
def test_scenes_in_region_upright_and_clear(held_out, seed):
    task = conf.load("task", "hang")
    sc = task["scenes"]
    for T in sample_scenes(task, 12, held_out=held_out, seed=seed):
        x, y, yaw = xyyaw(T)
        reg = sc["region"]
        assert reg["x"][0] <= x <= reg["x"][1] and reg["y"][0] <= y <= reg["y"][1]
        assert reg["yaw"][0] - 1e-9 <= yaw <= reg["yaw"][1] + 1e-9
        assert T[2, 3] == 0.0 and np.allclose(T[:3, 2], [0, 0, 1])
        assert footprint_clearance(task, T) >= sc["min_clearance"]


def test_impossible_region_is_an_error():
    task = conf.load("task", "place")
    task["scenes"]["region"] = {"x": [0.62, 0.62], "y": [0.18, 0.18], "yaw": [0.0, 0.0]}  # on the target
    with pytest.raises(RuntimeError, match="region too close"):
        sample_scenes(task, 1, held_out=True)
