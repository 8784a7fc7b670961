"""Typed artifacts that flow between the nodes of the DAG.

Conventions (one set, everywhere): metres, radians, seconds; images uint8 RGB H x W x 3; depth float32
metres with 0 where invalid; poses are 4 x 4 float64 matrices named ``T_a_b`` (frame b in frame a);
cameras follow OpenCV (x right, y down, z forward).

``truth`` fields carry the simulator's hidden record. Only plugins named ``sim`` and the quality metrics
may read them; a real plugin must work with ``truth=None``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from registry.codecs import DEPTH_STEP, TRUTH_STEP, H264, PackedDepth


@dataclass
class Camera:
    K: np.ndarray  # 3 x 3 intrinsics
    width: int
    height: int
    T_world_cam: np.ndarray | None = None  # known only for calibrated rigs (and the sim)


@dataclass
class RGBD:
    rgb: np.ndarray  # H x W x 3 uint8
    depth: np.ndarray  # H x W float32 metres, 0 = invalid


@dataclass
class StereoPair:
    left: np.ndarray  # H x W x 3 uint8, same camera as the RGBD captures
    right: np.ndarray
    baseline: float  # metres, right camera displaced along +x of the left


@dataclass
class Capture:
    """The user's input: ~15 RGBD images of initial scenes and one stereo pair."""

    task: str
    camera: Camera
    scenes: list[RGBD]
    stereo: StereoPair
    stereo_scene: int = 0  # which of ``scenes`` the stereo pair shows
    truth: dict[str, Any] | None = None

    def stereo_video(self) -> "Video":
        """The stereo pair's left image as a one-frame video (what a segmenter takes)."""
        return Video(frames=self.stereo.left[None], fps=1.0, scene=self.stereo_scene, truth=self.truth)


@dataclass
class Prompts:
    base: str
    extended: str
    grasp: str  # "<basic_color> <object_type>"
    target: str

    @property
    def objects(self) -> list[str]:
        return [self.grasp, self.target]


@dataclass
class Video:
    frames: np.ndarray  # T x H x W x 3 uint8
    fps: float
    scene: int  # index of the initial scene it starts from
    truth: dict[str, Any] | None = None


@dataclass
class DepthVideo:
    """Depth per frame. Pickled (the cache, a copy) packed (``PackedDepth``): quantised in steps of
    ``DEPTH_STEP`` of its logarithm, so within 0.1% of the value, 0.06% rms, against the calibrated
    depth's own ~0.3% AbsRel (``python -m flows.bench_storage``), and about 0.52 of float16's size once
    compressed; float32 again when loaded. The hidden truth's depth frames are packed at ``TRUTH_STEP``."""

    depth: np.ndarray  # T x H x W float32
    kind: str  # "metric" (metres) or "relative_disparity" (affine-invariant, larger = nearer)
    truth: dict[str, Any] | None = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["depth"] = PackedDepth.pack(self.depth, DEPTH_STEP)
        if isinstance(self.truth, dict) and isinstance(self.truth.get("depth"), np.ndarray):
            state["truth"] = {**self.truth, "depth": PackedDepth.pack(self.truth["depth"], TRUTH_STEP)}
        return state

    def __setstate__(self, state: dict) -> None:
        state = {**state, "depth": PackedDepth.unpack(state.get("depth"))}
        if isinstance(state.get("truth"), dict) and "depth" in state["truth"]:
            state["truth"] = {**state["truth"], "depth": PackedDepth.unpack(state["truth"]["depth"])}
        self.__dict__.update(state)


@dataclass
class DepthCalibration:
    """Eq. 3.1's fit of one relative depth video to the captured depth, not the metric depth itself: the
    depth node already stores the video, and the metric depth is a few array operations away
    (``flows.steps.calibrated``), so the cache keeps it once. ``coef`` holds the scale map's spline
    coefficients (``grid`` x ``grid``, or one) and then the shift; ``align`` each frame's affine map onto
    frame 0's relative values. ``kind="metric"``: the video was metric already, nothing to apply."""

    kind: str  # "relative_disparity" (a fit) or "metric" (the identity)
    grid: int = 0
    coef: np.ndarray | None = None  # K scale coefficients, then the shift b
    align: np.ndarray | None = None  # T x 2: (alpha, beta) per frame; frame 0 is (1, 0)
    max_depth: float = 5.0
    pixels: int = 0  # pixels the fit kept

    @property
    def scale(self) -> float:
        """The median of the scale coefficients (one number for the logs)."""
        return 1.0 if self.coef is None else float(np.median(self.coef[:-1]))

    @property
    def shift(self) -> float:
        return 0.0 if self.coef is None else float(self.coef[-1])


@dataclass
class Masks:
    """Instance masks of every prompt for every frame: 0 = background, i + 1 = ``labels[i]``."""

    labels: list[str]
    index: np.ndarray  # T x H x W uint8
    scores: np.ndarray | None = None  # T x len(labels) detection confidences
    truth: dict[str, Any] | None = None  # true masks of some frames, attached by the pipeline for metrics

    def of(self, label: str, frame: int | None = None) -> np.ndarray:
        """The mask of ``label``: on every frame (T x H x W), or on one."""
        index = self.index if frame is None else self.index[frame]
        return index == (self.labels.index(label) + 1)


@dataclass
class Mesh:
    name: str
    vertices: np.ndarray  # V x 3 float64, object frame, metres
    faces: np.ndarray  # F x 3 int64
    T_cam_mesh: np.ndarray | None = None  # where the capture's camera saw it (its reference pose), if known
    truth: dict[str, Any] | None = None  # e.g. T_obj_mesh: the mesh frame in the true object's frame

    def to_trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


@dataclass
class PoseTrack:
    """Poses of each object in the camera frame, per frame (``T_cam_obj``)."""

    fps: float
    poses: dict[str, np.ndarray]  # name -> T x 4 x 4
    valid: dict[str, np.ndarray]  # name -> T bool
    confidence: dict[str, np.ndarray] | None = None  # name -> T in [0, 1], where the tracker scores itself
    truth: dict[str, Any] | None = None  # the video's hidden record, passed along by the pipeline


@dataclass
class Demo:
    """One demonstration: the grasped object's pose relative to the target's first-frame pose."""

    scene: int
    fps: float
    T_target_grasp: np.ndarray  # T x 4 x 4, dense
    keyframes: np.ndarray | None = None  # indices into T_target_grasp
    progress: np.ndarray | None = None  # per keyframe, in [0, 1]
    truth: dict[str, Any] | None = None
    frames: np.ndarray | None = None  # the video frame of each pose (None: pose i is frame i)


@dataclass
class FilterVerdict:
    keep: list[bool]
    reasons: list[str]  # "" for kept demos


@dataclass
class Grasp:
    """A grasp as the end-effector pose in the object frame (``T_obj_ee``), with a quality score."""

    T_obj_ee: np.ndarray
    width: float
    score: float


@dataclass
class GripperSpec:
    """What a grasp planner knows of a robot's hand (``RobotPlugin.gripper``)."""

    spheres: np.ndarray  # N x 4 [x, y, z, r] in the grasp frame, hand fully open (collision proxy)
    max_opening: float  # metres between the fingers fully open
    min_width: float  # narrowest object width (m) the fingers can hold
    padding: float = 0.0  # m the grasp filter adds to every sphere against the grasped object (its pose is tracked)


@dataclass
class Episode:
    success: bool
    cause: str  # "" on success, else grasp_failed | slip | ik_unreachable | timeout | predicate_missed | target_knocked | track_lost
    steps: int
    final_error: dict[str, float] = field(default_factory=dict)


@dataclass
class EvalResult:
    robot: str
    episodes: list[Episode]
    video: np.ndarray | None = None  # one rollout, T x H x W x 3; pickled as H.264 (it is for people to watch)
    video_fps: float = 25.0

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        if isinstance(self.video, np.ndarray) and self.video.ndim == 4 and len(self.video):
            state["video"] = H264.encode(self.video, self.video_fps)
        return state

    def __setstate__(self, state: dict) -> None:
        if isinstance(state.get("video"), H264):
            state = {**state, "video": state["video"].decode()}
        self.__dict__.update(state)

    @property
    def success_rate(self) -> float:
        return float(np.mean([e.success for e in self.episodes])) if self.episodes else 0.0
