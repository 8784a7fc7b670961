"""The grasped object in the hand during an episode: where it is, from the arm's kinematics and the
grasp measured when the fingers closed, checked against what the camera sees (``Held``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.sim.observe import TrackLost, TruthObserver
from registry import se3, symmetry
from registry.contracts import RobotHandle


def agrees(expected: np.ndarray, T: np.ndarray, surface: np.ndarray | None, tol: float = 0.02) -> bool:
    """The object seen at ``T`` is where the hand says it is (``expected``). Judged on its surface: its
    centre and its ADD-S, so a tracker's flip between turns of a near-round object that look alike is
    not a disagreement; without a surface, on the position and a turn of under 45 deg."""
    if surface is not None:
        centre = surface.mean(axis=0)
        shift = np.linalg.norm(se3.apply(expected, centre[None]) - se3.apply(T, centre[None]))
        return shift < tol and symmetry.surface_distance(expected, T, surface) < tol
    dt, dr = se3.distance(T, expected)
    return dt < tol and np.degrees(dr) < 45.0


@dataclass
class Held:
    """The grasped object in the hand. The grasp measured when the fingers closed (``T_ee_obj``) and
    the arm's forward kinematics say where the object should be; the camera's pose is taken where it
    agrees with that (it sees a shift within the tolerance), the hand's where it does not, so a
    tracker that drifts while the fingers and the scene occlude the object neither steers the policy
    nor ends the episode. Seen elsewhere on ``reanchor_after`` observations in a row, the object has
    turned or shifted in the fingers, and the grasp is measured again from the seen pose (0: never).
    The tracker starts from where the camera last saw the object in the hand, carried along by the hand
    (``T_ee_seen``), not from the grasp: a mug shifts a centimetre in the fingers while carried, and ICP
    started from the grasp's stale pose settled on it near the target (align's misses, 2 cm off the rim).
    It has slipped out when the fingers close past it or lose contact with it (what the gripper itself
    senses)."""

    T_ee_obj: np.ndarray
    width: float  # the grasp's planned opening (m)
    body: int
    reanchor_after: int
    off: int = 0  # observations in a row that disagree with the hand
    reanchored: int = 0
    unseen: int = 0  # observations the tracker lost
    disagreed: int = 0
    attempts: int = 1  # grasps tried until this one held
    T_ee_seen: np.ndarray | None = None  # the object in the hand as last seen (None: the grasp's)

    def dropped(self, handle: RobotHandle) -> bool:
        return handle.gripper_opening() < 0.3 * self.width or not handle.touching(self.body)

    def pose(self, handle: RobotHandle, seen: TruthObserver, tol: float = 0.02) -> np.ndarray:
        """Where the held object is now (world)."""
        T_ee = handle.ee_pose()
        expected = T_ee @ self.T_ee_obj
        guess = expected if self.T_ee_seen is None else T_ee @ self.T_ee_seen
        try:
            T = seen.pose("grasp", guess=guess)
        except TrackLost:  # the hand still has it
            self.unseen += 1
            return expected
        if agrees(expected, T, getattr(seen, "surface", None), tol):
            self.off, self.T_ee_seen = 0, se3.inv(T_ee) @ T
            return T
        self.off, self.disagreed = self.off + 1, self.disagreed + 1
        if self.reanchor_after and self.off >= self.reanchor_after:
            self.T_ee_obj = self.T_ee_seen = se3.inv(T_ee) @ T
            self.off, self.reanchored = 0, self.reanchored + 1
            return T
        return expected

    def T_ee_now(self) -> np.ndarray:
        """The object in the hand as last seen there, else as measured at the grasp."""
        return self.T_ee_obj if self.T_ee_seen is None else self.T_ee_seen

    def stats(self) -> dict[str, float]:
        return {"reanchored": float(self.reanchored), "unseen_steps": float(self.unseen),
                "disagreed_steps": float(self.disagreed), "grasp_attempts": float(self.attempts)}
