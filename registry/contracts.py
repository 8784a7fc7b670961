"""One contract per plugin kind: what a plugin of that kind takes and gives.

A plugin is a class registered under the entry-point group ``marionette.<kind>``. Hydra hands it the
options of its YAML (``conf/<kind>/<name>.yaml``) as keyword arguments. ``version`` is part of every
cache key: bump it when a change alters outputs in a way the module's source hash would not show
(the source of the plugin's own module is hashed into the key automatically).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np

from registry.artifacts import (
    Camera,
    Capture,
    Demo,
    DepthVideo,
    FilterVerdict,
    Grasp,
    Masks,
    Mesh,
    PoseTrack,
    Prompts,
    Video,
)


class Plugin(ABC):
    version: str = "1"

    def __init__(self, **options: Any):
        self.options = options


class CapturePlugin(Plugin):
    @abstractmethod
    def capture(self, task: dict) -> Capture:
        """Initial RGBD images of the task's scene (``task`` is the resolved ``conf/task`` YAML)."""


class PrompterPlugin(Plugin):
    @abstractmethod
    def expand(self, base_prompt: str, images: list[np.ndarray]) -> Prompts:
        """Extended video prompt (the seed's Figure 3.2) and the two entity names (Figure 3.3).

        ``images[0]`` is the reference image; the others are the remaining initial scenes, in which
        only the grasped object was moved."""


class VideoPlugin(Plugin):
    @abstractmethod
    def generate(self, capture: Capture, scene: int, prompts: Prompts, task: dict, seed: int) -> Video:
        """One demonstration video starting from ``capture.scenes[scene]``."""


class InterpolatorPlugin(Plugin):
    @abstractmethod
    def interpolate(self, video: Video, factor: int) -> Video:
        """Raise the frame rate by ``factor`` (16 -> 32 fps: T frames become factor * (T - 1) + 1)."""


class DepthPlugin(Plugin):
    @abstractmethod
    def estimate(self, video: Video) -> DepthVideo:
        """Per-frame depth of the video, metric or relative (calibrated afterwards by eq. 3.1)."""


class SegmenterPlugin(Plugin):
    @abstractmethod
    def segment(self, video: Video, prompts: list[str]) -> Masks:
        """Masks of all prompts at once in every frame, with suppression across prompts.
        (A single image comes as a one-frame video.)"""


class MeshPlugin(Plugin):
    @abstractmethod
    def reconstruct(self, capture: Capture, masks: Masks, name: str) -> Mesh:
        """Metric mesh of object ``name`` from the stereo pair and its masks (frame 0 of ``masks``)."""


class TrackerPlugin(Plugin):
    @abstractmethod
    def track(
        self, video: Video, depth: DepthVideo, masks: Masks, meshes: dict[str, Mesh], camera: Camera
    ) -> PoseTrack:
        """Register every mesh on frame 0 (from its mask), then track it through the video."""


class FilterPlugin(Plugin):
    @abstractmethod
    def judge(self, demos: list[Demo], tracks: list[PoseTrack], task: dict) -> FilterVerdict:
        """Which demonstrations to keep (the seed rejects by hand; these plugins do it automatically)."""


class PolicyPlugin(Plugin):
    @abstractmethod
    def train(self, demos: list[Demo], out_path: str) -> dict:
        """Train on keyframed demos, save a checkpoint at ``out_path``; return training metrics."""

    @abstractmethod
    def load(self, path: str) -> "PolicyRunner":
        """A runner for closed-loop use."""


class PolicyRunner(ABC):
    @abstractmethod
    def predict(self, T_target_grasp: np.ndarray) -> tuple[np.ndarray, float]:
        """From the current relative pose: the next ``horizon`` poses (H x 4 x 4) and the progress."""


class GraspPlugin(Plugin):
    @abstractmethod
    def propose(
        self,
        mesh: Mesh,
        T_world_obj: np.ndarray,
        target_mesh: Mesh,
        T_world_target: np.ndarray,
        final_poses: np.ndarray,
        gripper: dict,
    ) -> list[Grasp]:
        """Grasps on ``mesh``, best first, that stay clear of the target at ``final_poses``
        (the planned world poses of the object near 95% progress) and of the table at the start."""


class RobotPlugin(Plugin):
    """An embodiment: its MuJoCo model, its IK and its gripper. Everything else is shared.

    Options come from ``conf/robot/<name>.yaml`` (description file, end-effector frame, home pose,
    joint limits, gripper, grasp offset), so another arm needs a YAML, not code.
    """

    @abstractmethod
    def attach(self, spec, T_world_base: np.ndarray) -> None:
        """Add the arm, its gripper and their actuators to a scene ``mujoco.MjSpec``."""

    @abstractmethod
    def bind(self, model, data) -> "RobotHandle":
        """Handle to the arm inside a compiled scene."""


class RobotHandle(ABC):
    """Control of one arm in a running simulation. ``T_world_ee`` is the grasp frame: origin between
    the fingertips, z along the approach direction, y along the finger closing axis."""

    home_q: np.ndarray
    max_opening: float  # metres between the fingers when fully open

    @abstractmethod
    def reset(self, q: np.ndarray | None = None) -> None:
        """Set the arm to ``q`` (default home) with the gripper open, at rest."""

    @abstractmethod
    def q(self) -> np.ndarray:
        """Current arm joint positions."""

    @abstractmethod
    def ee_pose(self) -> np.ndarray:
        """Current ``T_world_ee`` (from the simulator state)."""

    @abstractmethod
    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_world_ee`` of arm joint positions ``q`` (kinematics only, the simulation untouched)."""

    @abstractmethod
    def ik(self, T_world_ee: np.ndarray, q_init: np.ndarray | None = None) -> np.ndarray | None:
        """Joint positions reaching ``T_world_ee`` within tolerance, or None when unreachable."""

    @abstractmethod
    def command(self, q: np.ndarray) -> None:
        """Set the arm's joint position targets (actuators track them as physics steps)."""

    @abstractmethod
    def grip(self, close: bool) -> None:
        """Close or open the gripper (by actuator command, not by welding)."""

    @abstractmethod
    def gripper_opening(self) -> float:
        """Current distance between the fingers (metres)."""


KINDS: dict[str, type[Plugin]] = {
    "capture": CapturePlugin,
    "prompter": PrompterPlugin,
    "video": VideoPlugin,
    "interpolator": InterpolatorPlugin,
    "depth": DepthPlugin,
    "segmenter": SegmenterPlugin,
    "mesh": MeshPlugin,
    "tracker": TrackerPlugin,
    "filter": FilterPlugin,
    "policy": PolicyPlugin,
    "grasp": GraspPlugin,
    "robot": RobotPlugin,
}

__all__ = ["KINDS", "Plugin", "PolicyRunner", "RobotHandle"] + [c.__name__ for c in KINDS.values()]
