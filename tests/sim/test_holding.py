"""The slip check judges the held object's surface: a tracker's flip of a round object about its axis
is not a slip; the object a centimetre and more off the hand is."""
import numpy as np

from plugins.sim import objects
from plugins.sim.episode import holding
from plugins.sim.observe import surface_points
from registry import se3
from registry.artifacts import Mesh
from tests.perception.conftest import load_task


class Hand:
    def ee_pose(self):
        return se3.trans(0.5, 0.0, 0.3)


class Seen:
    def __init__(self, T, surface):
        self.T, self.surface = T, surface

    def pose(self, role, guess=None):
        return self.T


def _surface(task: str) -> np.ndarray:
    m = objects.mesh(load_task(task)["grasp"])
    return surface_points(Mesh("g", np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)))


def test_a_flip_about_a_round_objects_axis_is_not_a_slip_but_a_shift_is():
    hand, T_ee_obj = Hand(), se3.trans(z=0.1)
    held = hand.ee_pose() @ T_ee_obj
    bowl = _surface("stack")
    assert holding(hand, Seen(held @ se3.rot("z", np.radians(70)), bowl), T_ee_obj)  # 70 deg about its axis
    assert not holding(hand, Seen(se3.trans(x=0.03) @ held, bowl), T_ee_obj)
    hanger = _surface("hang")  # not round: the same turn moves its surface by centimetres
    assert not holding(hand, Seen(held @ se3.rot("z", np.radians(70)), hanger), T_ee_obj)
