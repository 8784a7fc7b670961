"""One contract per plugin kind: what a plugin of that kind takes and gives.

A plugin is a class registered under the entry-point group ``marionette.<kind>``. Hydra hands it the
options of its YAML (``conf/<kind>/<name>.yaml``) as keyword arguments. ``version`` is part of every
cache key: bump it when a change alters outputs in a way the module's source hash would not show
(the source of the plugin's own module is hashed into the key automatically).
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from registry.handles import PolicyRunner, RobotHandle  # noqa: F401  (what two kinds hand out)
from registry.options import NoOptions, as_dict, parse

from registry.artifacts import (
    Camera,
    Capture,
    Demo,
    DepthVideo,
    EvalResult,
    FilterVerdict,
    Grasp,
    GripperSpec,
    Masks,
    Mesh,
    PoseTrack,
    Prompts,
    Video,
)


class Plugin(ABC):
    """``Options`` (a dataclass) declares the plugin's options once: names, types, defaults, docs.
    The constructor parses the YAML's keyword arguments into ``self.opts`` (a bad key or value is a
    ``ConfigError`` naming it); ``self.options`` is the same as a plain dict."""

    version: str = "1"
    kind: ClassVar[str] = ""
    Options: ClassVar[type] = NoOptions

    def __init__(self, **options: Any):
        self.opts = parse(self.Options, options, self.kind or type(self).__name__)
        self.options = as_dict(self.opts)

    def preflight(self) -> None:
        """Check what this plugin will read (input files, model weights) before any node of the run
        computes; raise an ``InputError`` whose one line names the file and what is wrong with it. Keep it
        cheap: headers and sizes, not the work itself."""

    def fingerprint(self) -> str:
        """What the plugin reads from outside its options (the contents of an input folder), as a digest
        that enters every cache key of its node: a folder edited in place is then read again, not served
        stale from the cache. "" (the default): the options say it all."""
        return ""


class CapturePlugin(Plugin):
    kind = "capture"

    @abstractmethod
    def capture(self, task: dict) -> Capture:
        """Initial RGBD images of the task's scene (``task`` is the resolved ``conf/task`` YAML)."""


class PrompterPlugin(Plugin):
    kind = "prompter"

    @abstractmethod
    def expand(self, base_prompt: str, images: list[np.ndarray]) -> Prompts:
        """Extended video prompt (the seed's Figure 3.2) and the two entity names (Figure 3.3).

        ``images[0]`` is the reference image; the others are the remaining initial scenes, in which
        only the grasped object was moved."""


class VideoPlugin(Plugin):
    kind = "video"

    @abstractmethod
    def generate(self, capture: Capture, scene: int, prompts: Prompts, task: dict, seed: int) -> Video:
        """One demonstration video starting from ``capture.scenes[scene]``."""


class InterpolatorPlugin(Plugin):
    kind = "interpolator"

    @abstractmethod
    def interpolate(self, video: Video, factor: int) -> Video:
        """Raise the frame rate by ``factor`` (16 -> 32 fps: T frames become factor * (T - 1) + 1)."""


class DepthPlugin(Plugin):
    kind = "depth"

    @abstractmethod
    def estimate(self, video: Video) -> DepthVideo:
        """Per-frame depth of the video, metric or relative (calibrated afterwards by eq. 3.1)."""


class SegmenterPlugin(Plugin):
    kind = "segmenter"

    @abstractmethod
    def segment(self, video: Video, prompts: list[str]) -> Masks:
        """Masks of all prompts at once in every frame, with suppression across prompts.
        (A single image comes as a one-frame video.)"""


class MeshPlugin(Plugin):
    kind = "mesh"

    @abstractmethod
    def reconstruct(self, capture: Capture, masks: Masks, name: str) -> Mesh:
        """Metric mesh of object ``name`` from the stereo pair and its masks (frame 0 of ``masks``)."""


class TrackerPlugin(Plugin):
    kind = "tracker"

    @abstractmethod
    def track(
        self, video: Video, depth: DepthVideo, masks: Masks, meshes: dict[str, Mesh], camera: Camera
    ) -> PoseTrack:
        """Register every mesh on frame 0 (from its mask), then track it through the video."""

    def tracks_online(self) -> bool:
        """Whether ``follow`` works (the rollout's camera observer needs it)."""
        return type(self).follow is not TrackerPlugin.follow

    def follow(self, mesh: Mesh, camera: Camera):
        """An online tracker of one object: ``first(depth, mask)`` then ``update(depth, mask)`` per frame,
        each giving ``(T_cam_obj or None, confidence, valid)``."""
        raise NotImplementedError(f"{type(self).__name__} cannot track online")


class FilterPlugin(Plugin):
    kind = "filter"

    @abstractmethod
    def judge(self, demos: list[Demo], tracks: list[PoseTrack], prompts: Prompts, task: dict,
              meshes: dict[str, Mesh] | None) -> FilterVerdict:
        """Which demonstrations to keep (the seed rejects by hand; these plugins do it automatically).
        ``meshes`` (by object name) let a filter judge shape agreement, such as one object passing
        through the other."""


class PolicyPlugin(Plugin):
    kind = "policy"

    @abstractmethod
    def train(self, demos: list[Demo], out_path: str) -> dict:
        """Train on keyframed demos, save a checkpoint at ``out_path``; return training metrics."""

    @abstractmethod
    def load(self, path: str) -> "PolicyRunner":
        """A runner for closed-loop use."""


class GraspPlugin(Plugin):
    kind = "grasp"

    @abstractmethod
    def propose(
        self,
        mesh: Mesh,
        T_world_obj: np.ndarray,
        target_mesh: Mesh,
        T_world_target: np.ndarray,
        final_poses: np.ndarray,
        gripper: GripperSpec,
    ) -> list[Grasp]:
        """Grasps on ``mesh``, best first, that stay clear of the target at ``final_poses``
        (the planned world poses of the object near 95% progress) and of the table at the start."""


class RobotPlugin(Plugin):
    """An embodiment: its MuJoCo model, its IK and its gripper. Everything else is shared.

    Options come from ``conf/robot/<name>.yaml`` (description file, end-effector frame, home pose,
    joint limits, gripper, grasp offset), so another arm needs a YAML, not code. An evaluator uses a
    robot only through this class and ``RobotHandle``.
    """

    kind = "robot"
    label: str  # the robot's name in reports; its MuJoCo names are prefixed ``<label>/``

    @property
    @abstractmethod
    def gripper(self) -> GripperSpec:
        """The hand as the grasp planner sees it (collision spheres in the grasp frame, opening)."""

    @abstractmethod
    def attach(self, spec, T_world_base: np.ndarray | None = None) -> None:
        """Add the arm, its gripper and their actuators to a scene ``mujoco.MjSpec`` with the base at
        ``T_world_base`` (None: the plugin's default base pose), before the scene is compiled."""

    @abstractmethod
    def bind(self, model, data) -> "RobotHandle":
        """Handle to the arm inside the compiled scene (``mujoco.MjModel``, ``mujoco.MjData``)."""


class EvaluatorPlugin(Plugin):
    """Runs a trained policy closed loop on a robot and judges each episode (the seed's Section 3.5).

    ``sim`` is the MuJoCo world; a real robot's cell or another simulator is another plugin."""

    kind = "evaluator"

    @abstractmethod
    def evaluate(self, task: dict, robot: RobotPlugin, policy: PolicyRunner, grasp: GraspPlugin,
                 meshes: dict[str, Mesh], prompts: Prompts, episodes: int, seed: int,
                 record_video: bool, only: list[int] | None = None, segmenter: SegmenterPlugin | None = None,
                 tracker: TrackerPlugin | None = None) -> EvalResult:
        """``episodes`` episodes from initial scenes drawn by ``seed`` (never the demo scenes); with
        ``only``, just those episode indices. Episode ``i`` depends only on ``(seed, i)``: the policy is
        reset with a seed of its own (``PolicyRunner.reset``). ``segmenter`` and ``tracker`` are the
        pipeline's, for an evaluator that perceives the objects as the pipeline does."""

    def check_uses(self, plugins: dict[str, Plugin]) -> None:
        """Raise a ``ConfigError`` at start when the plugins it will be handed cannot work with it."""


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
    "evaluator": EvaluatorPlugin,
}

__all__ = ["KINDS", "Plugin", "PolicyRunner", "RobotHandle"] + [c.__name__ for c in KINDS.values()]
