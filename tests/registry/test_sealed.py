"""check_truth: a plugin that reads the simulator's hidden record is caught; one that only passes it
along is not, and what it passed along is readable again downstream."""
import numpy as np
import pytest

from registry.artifacts import Camera, Mesh, Video
from registry.sealed import Sealed, SealedPlugin, TruthRead, seal, unseal


def _video():
    return Video(frames=np.zeros((3, 8, 8, 3), np.uint8), fps=4.0, scene=0, truth={"poses": {}, "task": {}})


def test_every_read_of_a_sealed_record_raises_and_names_the_plugin():
    s = Sealed({"a": 1}, "tracker=x")
    for read in (lambda: s["a"], lambda: "a" in s, lambda: len(s), lambda: bool(s), lambda: s.get("a"),
                 lambda: list(s), lambda: {**s}):
        with pytest.raises(TruthRead, match="tracker=x"):
            read()


def test_seal_and_unseal_reach_into_lists_and_dicts_of_artifacts():
    v = _video()
    sealed = seal({"m": [v]}, "p")
    assert isinstance(sealed["m"][0].truth, Sealed) and v.truth == {"poses": {}, "task": {}}
    back = unseal({"out": Mesh("m", np.zeros((1, 3)), np.zeros((0, 3), int), truth={"from": sealed["m"][0].truth})})
    assert back["out"].truth == {"from": v.truth}


def test_a_plugin_that_passes_the_record_along_is_not_caught():
    from plugins.interpolator.linear import LinearInterpolator

    out = SealedPlugin(LinearInterpolator(), "interpolator=linear").interpolate(_video(), 2)
    assert out.truth == {"poses": {}, "task": {}} and len(out.frames) == 5


def test_the_oracle_tracker_is_caught():
    from plugins.tracker.sim import SimTracker

    cam = Camera(K=np.eye(3), width=8, height=8, T_world_cam=np.eye(4))
    with pytest.raises(TruthRead, match="tracker=sim"):
        SealedPlugin(SimTracker(), "tracker=sim").track(_video(), None, None, None, cam)
