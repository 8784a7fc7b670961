"""The run-time handles two plugin kinds hand out (``PolicyPlugin.load``, ``RobotPlugin.bind``): what the
evaluation loop calls every control step. The kinds' contracts are in ``registry.contracts``."""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from registry.artifacts import GripperSpec


class PolicyRunner(ABC):
    @abstractmethod
    def reset(self, seed: int) -> None:
        """Start a new episode: forget the observation history and reseed the sampler, so that an
        episode's outcome depends on its own seed only, not on the episodes run before it."""

    @abstractmethod
    def predict(self, T_target_grasp: np.ndarray) -> tuple[np.ndarray, float]:
        """From the current relative pose: the next ``horizon`` poses (H x 4 x 4) and the progress."""


class RobotHandle(ABC):
    """Control of one arm in a running simulation. ``T_world_ee`` is the grasp frame: origin between
    the fingertips, z along the approach direction, y along the finger closing axis. Joint vectors are
    the arm's joints only (fingers excluded), in the plugin's order; ``q`` of a continuous joint is its
    angle. The handle never steps the simulation: the scene owner does."""

    home_q: np.ndarray  # the arm's rest pose
    max_opening: float  # metres between the fingers when fully open
    gripper: GripperSpec  # the plugin's ``RobotPlugin.gripper``
    timestep: float  # seconds per physics step of the bound model (the motion primitives' default dt)

    @abstractmethod
    def reset(self, q: np.ndarray | None = None) -> None:
        """Set the arm to ``q`` (default home) with the gripper open, at rest, targets at ``q``."""

    @abstractmethod
    def q(self) -> np.ndarray:
        """Current arm joint positions."""

    @abstractmethod
    def qd(self) -> np.ndarray:
        """Current arm joint velocities."""

    @abstractmethod
    def ee_pose(self) -> np.ndarray:
        """Current ``T_world_ee`` (from the simulator state)."""

    @abstractmethod
    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_world_ee`` of arm joint positions ``q`` (kinematics only, the simulation untouched)."""

    @abstractmethod
    def ik(self, T_world_ee: np.ndarray, q_init: np.ndarray | None = None, local: bool = False) -> np.ndarray | None:
        """Joint positions reaching ``T_world_ee`` within tolerance, or None when unreachable; searched
        from ``q_init`` (default: the current ``q``) first. Deterministic given its arguments: any
        restarts are seeded afresh on every call, never by the calls before. ``local``: from ``q_init``
        only, no restarts (a step along a path: a restart lands on another branch, which a path step
        rejects as a jump anyway, so the restarts would only cost time)."""

    @abstractmethod
    def command(self, q: np.ndarray) -> None:
        """Set the arm's joint position targets (clipped to the limits; actuators track them as
        physics steps)."""

    @abstractmethod
    def target(self) -> np.ndarray:
        """The arm's current joint position targets (the last ``command``, as clipped)."""

    @abstractmethod
    def grip(self, close: bool) -> None:
        """Close or open the gripper (by actuator command, not by welding)."""

    @abstractmethod
    def gripper_opening(self) -> float:
        """Current distance between the fingers (metres)."""

    @abstractmethod
    def touching(self, body_id: int) -> bool:
        """Whether the fingers (every one of them) are in contact with body ``body_id`` now."""

    @abstractmethod
    def arm_collides(self, q: np.ndarray, ignore_bodies: Sequence[int] = (), obstacles: Sequence = ()) -> bool:
        """Whether the arm set kinematically at ``q`` would penetrate anything that is not the robot:
        any robot body but the fingers against any other body not in ``ignore_bodies`` (the table, the
        target, ...), or against one of ``obstacles``, ``(Mesh, T_world_mesh)`` pairs: what the robot
        perceives in place of a body it ignores (the reconstructed target at its tracked pose). The
        simulation state is left as it was."""
