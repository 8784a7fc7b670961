"""The in-hand check judges the held object's surface: a tracker's flip of a round object about its axis
does not disagree with the hand; the object a centimetre and more off the hand does."""
import numpy as np

from plugins.sim import objects
from plugins.sim.holding import agrees
from plugins.sim.observe import surface_points
from registry import se3
from registry.artifacts import Mesh
from tests.perception.conftest import load_task


def _surface(task: str) -> np.ndarray:
    m = objects.mesh(load_task(task)["grasp"])
    return surface_points(Mesh("g", np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)))


def test_a_flip_about_a_round_objects_axis_agrees_with_the_hand_but_a_shift_does_not():
    held = se3.trans(0.5, 0.0, 0.4)
    bowl = _surface("stack")
    assert agrees(held, held @ se3.rot("z", np.radians(70)), bowl)  # 70 deg about its axis
    assert not agrees(held, se3.trans(x=0.03) @ held, bowl)
    hanger = _surface("hang")  # not round: the same turn moves its surface by centimetres
    assert not agrees(held, held @ se3.rot("z", np.radians(70)), hanger)
    assert agrees(held, se3.trans(x=0.005) @ held, None) and not agrees(held, se3.trans(x=0.03) @ held, None)


class Hand:
    def __init__(self):
        self.T, self.opening, self.contact = se3.trans(0.5, 0.0, 0.3), 0.05, True

    def ee_pose(self):
        return self.T

    def gripper_opening(self):
        return self.opening

    def touching(self, body):
        return self.contact


class Seen:
    """Reports the poses it is given, one per call (None: the track is lost)."""

    surface = None

    def __init__(self, poses):
        self.poses = list(poses)

    def pose(self, role, guess=None):
        from plugins.sim.observe import TrackLost

        T = self.poses.pop(0)
        if T is None:
            raise TrackLost("hidden")
        return T


def test_held_object_follows_the_hand_through_a_tracker_glitch_and_a_lost_track_then_the_seen_shift():
    from plugins.sim.holding import Held

    hand, T_ee_obj = Hand(), se3.trans(z=0.1)
    held = Held(T_ee_obj, width=0.05, body=0, reanchor_after=3)
    there = hand.ee_pose() @ T_ee_obj
    shifted = se3.trans(x=0.03) @ there
    near = se3.trans(x=0.004) @ there
    seen = Seen([near, shifted, None, there, shifted, shifted, shifted])
    assert np.allclose(held.pose(hand, seen), near)  # agrees: the camera's pose
    assert np.allclose(held.pose(hand, seen), there)  # a one-off 3 cm jump: the hand's
    assert np.allclose(held.pose(hand, seen), there)  # lost: the hand's
    assert np.allclose(held.pose(hand, seen), there)
    assert np.allclose(held.pose(hand, seen), there) and np.allclose(held.pose(hand, seen), there)
    assert np.allclose(held.pose(hand, seen), shifted)  # three in a row: it moved in the fingers
    assert np.allclose(held.T_ee_obj, se3.inv(hand.ee_pose()) @ shifted)
    assert held.stats() == {"reanchored": 1.0, "unseen_steps": 1.0, "disagreed_steps": 4.0, "grasp_attempts": 1.0}
    assert not held.dropped(hand)
    hand.opening = 0.005  # the fingers closed past it
    assert held.dropped(hand)
    hand.opening, hand.contact = 0.05, False
    assert held.dropped(hand)


class Guessed(Seen):
    """As Seen, and keeps the guess each call was given."""

    def __init__(self, poses):
        super().__init__(poses)
        self.guesses = []

    def pose(self, role, guess=None):
        self.guesses.append(guess)
        return super().pose(role, guess)


def test_the_tracker_starts_from_where_the_camera_last_saw_the_object_in_the_hand_not_from_the_grasp():
    from plugins.sim.holding import Held

    hand, T_ee_obj = Hand(), se3.trans(z=0.1)
    held = Held(T_ee_obj, width=0.05, body=0, reanchor_after=3)
    slid = se3.trans(y=0.012) @ hand.ee_pose() @ T_ee_obj  # it slid 1.2 cm in the fingers: still agrees
    seen = Guessed([slid, None, None, se3.trans(x=0.03) @ slid, None])
    assert np.allclose(held.pose(hand, seen), slid)
    assert np.allclose(seen.guesses[0], hand.ee_pose() @ T_ee_obj)  # nothing seen in the hand yet: the grasp
    hand.T = se3.trans(0.1, 0.05, 0.02) @ hand.T @ se3.rot("z", 0.4)  # the hand carries it on
    carried = hand.ee_pose() @ se3.inv(Hand().ee_pose()) @ slid
    held.pose(hand, seen)
    assert np.allclose(seen.guesses[1], carried)  # the slide carried along, not the grasp's stale pose
    held.pose(hand, seen)
    held.pose(hand, seen)  # a 3 cm jump disagrees: it is not where the object was last seen
    held.pose(hand, seen)
    assert np.allclose(seen.guesses[4], carried)
