"""What the rollout knows of the objects: the observers of ``plugins/sim/episode.py``.

``CameraObserver`` is what a robot with a calibrated camera sees. On every call it renders the camera,
segments the prompts with the configured segmenter and tracks the object with the configured tracker
(``TrackerPlugin.follow``) in the frame of the mesh the pipeline built, so the gripper and the arm
occlude it for real. The target is registered once, at the start (it is not moved on purpose). The
robot's own pixels are removed from the masks first: a real robot renders its model at its measured
joint angles into the calibrated camera (a self-filter); here the simulator's segmentation of the robot's
bodies stands for that render. Each mask is also kept to the pieces near where the object was last seen
(the target: where the capture saw it), so a same-coloured link or a distractor elsewhere is not taken
for it.

``TruthObserver`` (``evaluator.observe=sim``) is the oracle: poses read from the simulator.
"""
from __future__ import annotations

import cv2
import numpy as np

from plugins.sim.replay import mesh_offset
from registry import se3, symmetry
from registry.artifacts import Mesh, Prompts, Video
from registry.sealed import TruthRead


def surface_points(mesh: Mesh | None, n: int = 300) -> np.ndarray | None:
    """Points on the grasped object's mesh, for judging where its surface is (the slip check)."""
    if mesh is None or len(mesh.faces) == 0:
        return None
    return np.asarray(mesh.to_trimesh().sample(n, seed=np.random.default_rng(0)))


class TrackLost(Exception):
    """The tracker cannot find the object; the episode fails with cause ``track_lost``."""


class TruthObserver:
    """The rollout's oracle: each object's pose read from the simulator, expressed in its mesh's frame."""

    def __init__(self, world, meshes: dict[str, Mesh], prompts: Prompts):
        self.world = world
        self.errors: list[float] = []
        # from the meshes alone, so set before the offsets (which read the truth and may be sealed)
        self.axis = symmetry.axis_of(meshes[prompts.grasp]) if prompts.grasp in meshes else None
        self.surface = surface_points(meshes.get(prompts.grasp))
        self.offset = {}
        for role, name in (("grasp", prompts.grasp), ("target", prompts.target)):
            T = mesh_offset(meshes.get(name))
            self.offset[role] = np.eye(4) if T is None else T

    def pose(self, role: str, guess: np.ndarray | None = None) -> np.ndarray:
        """T_world_mesh of ``role`` ("grasp" or "target") now; ``guess``: where it should be. A symmetric
        grasped object's turn about its axis is written as the demonstrations write it (canonical in the
        target's pose), so the policy sees what it learned from."""
        T = self.seen(role, guess)
        if role != "grasp" or self.axis is None:
            return T
        T_world_target = self.pose("target")
        return T_world_target @ symmetry.canonical(se3.inv(T_world_target) @ T, self.axis)

    def seen(self, role: str, guess: np.ndarray | None = None) -> np.ndarray:
        """The observed pose, in the observer's own terms (here: the simulator's; ``guess`` unused)."""
        return self.world.pose(role) @ self.offset[role]


class CameraObserver(TruthObserver):
    """Poses from the camera: segmenter and tracker, as in the pipeline (see the module's docstring)."""

    def __init__(self, world, meshes: dict[str, Mesh], prompts: Prompts, segmenter, tracker,
                 near_px: int = 40):
        try:  # the offsets: for the track-error metric only, never for a decision
            super().__init__(world, meshes, prompts)
        except TruthRead:  # check_truth: sealed, so no metric
            self.offset = None
        self.segmenter, self.prompts, self.near_px = segmenter, prompts, near_px
        self.camera = world.camera
        self.names = {"grasp": prompts.grasp, "target": prompts.target}
        self.trackers = {role: tracker.follow(meshes[name], self.camera) for role, name in self.names.items()}
        self.prior = {"target": meshes[prompts.target].T_cam_mesh, "grasp": None}
        self.target: np.ndarray | None = None

    def seen(self, role: str, guess: np.ndarray | None = None) -> np.ndarray:
        """As seen now; ``guess`` (world) is where the robot expects it (held: moved with the hand), the
        tracker's first starting point."""
        if role == "target" and self.target is not None:
            return self.target
        rgbd = self.world.render()
        mask = self.mask(rgbd.rgb, role)
        trk = self.trackers[role]
        if trk.T is None:
            T, conf, ok = trk.first(rgbd.depth, mask)
        else:
            g = None if guess is None else se3.inv(self.camera.T_world_cam) @ guess
            T, conf, ok = trk.update(rgbd.depth, mask, guess=g)
        if not ok:
            raise TrackLost(f"{self.names[role]}: confidence {conf:.2f}")
        T_world = self.camera.T_world_cam @ T
        if self.offset is not None:
            truth = super().seen(role)
            self.errors.append(float(np.linalg.norm(T_world[:3, 3] - truth[:3, 3])))
        if role == "target":
            self.target = T_world
        return T_world

    def mask(self, rgb: np.ndarray, role: str) -> np.ndarray:
        masks = self.segmenter.segment(Video(frames=rgb[None], fps=1.0, scene=-1), self.prompts.objects)
        mask = masks.of(self.names[role], 0) & ~self.world.segmentation()["robot"]
        T_cam = self.trackers[role].T if self.trackers[role].T is not None else self.prior[role]
        if T_cam is None or not mask.any():
            return mask
        near = self.trackers[role].model.silhouette(T_cam, self.trackers[role].K, mask.shape)
        near = cv2.dilate(near.astype(np.uint8), np.ones((2 * self.near_px + 1,) * 2, np.uint8)) > 0
        n, labels = cv2.connectedComponents(mask.astype(np.uint8))
        keep = np.zeros(n, dtype=bool)
        keep[np.unique(labels[near & mask])] = True
        keep[0] = False
        return keep[labels]
