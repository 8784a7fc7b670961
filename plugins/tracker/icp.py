"""tracker=icp: model-based 6D tracking on RGB-D with open3d's point-to-plane ICP: a global search over
orientations on frame 0, then frame to frame with the expected orientation held where the view leaves
it open; per-frame confidence; re-registration when lost (the method: ``plugins/tracker/follow.py``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.tracker.follow import ObjectTracker
from plugins.tracker.model import Model
from registry.artifacts import Camera, DepthVideo, Masks, Mesh, PoseTrack, Video
from registry.contracts import TrackerPlugin
from registry.options import check


class IcpTracker(TrackerPlugin):
    version = "7"

    @dataclass(frozen=True)
    class Options:
        model_points: int = 4000  # points sampled on each mesh
        voxel: float = 0.004  # metres: the observed cloud's voxel size
        max_points: int = 600  # observed points kept per frame (after the voxel grid)
        inlier: float = 0.01  # metres: an observed point this near the model agrees with it (calibrated depth: ~1% off)
        track_dist: float = 0.06  # metres: ICP's correspondence distance from the previous pose
        iterations: int = 20  # per ICP stage
        spins: int = 3  # turns about z per cube rotation at registration (24 x spins hypotheses)
        polish_top: int = 4  # best fits refined again from small turns about them ...
        polish_deg: float = 15.0  # ... of this many degrees about each axis
        tie: float = 0.05  # fits this close to the best score may be its symmetric twins
        min_confidence: float = 0.6  # below: the track is lost on that frame
        min_pixels: int = 30  # fewer masked depth pixels: nothing to track
        erode_px: int = 2  # the mask's edge pixels (mixed depth) are dropped
        retry_every: int = 4  # while lost, registration from scratch is tried on every n-th frame
        max_turn_deg: float = 10.0  # per frame since the last good one: how far tracking or a re-registration may turn
        hold_tie: float = 0.03  # frame to frame: the expected orientation is kept unless a turn fits this much better
        hold_iterations: int = 3  # ... after so many ICP steps from it
        reach_deg: float = 45.0  # re-registration: grid starts whose coarse pass ends this far beyond the turn bound are dropped
        handle_px: int = 12  # first registration: a round body's turn from its handle, where its silhouette beside the body's agrees with the mask on this many more pixels (0: off)
        upright_deg: float = 25.0  # first registration: fits with the mesh's up this near the capture's are preferred (0: off)

        def __post_init__(self):
            for k in ("model_points", "max_points", "iterations", "spins", "min_pixels", "retry_every"):
                check(getattr(self, k) >= 1, k, f"must be >= 1, got {getattr(self, k)}")
            for k in ("voxel", "inlier", "track_dist", "max_turn_deg"):
                check(getattr(self, k) > 0, k, f"must be > 0 (metres), got {getattr(self, k)}")
            check(self.reach_deg > 0, "reach_deg", f"must be > 0 (degrees), got {self.reach_deg}")
            check(0.0 <= self.min_confidence < 1.0, "min_confidence", f"must be in [0, 1), got {self.min_confidence}")
            check(self.tie >= 0, "tie", f"must be >= 0, got {self.tie}")
            check(self.erode_px >= 0, "erode_px", f"must be >= 0, got {self.erode_px}")
            check(self.handle_px >= 0, "handle_px", f"must be >= 0 (pixels), got {self.handle_px}")
            check(0.0 <= self.upright_deg <= 90.0, "upright_deg", f"must be in [0, 90] (degrees), got {self.upright_deg}")

    def follow(self, mesh: Mesh, camera: Camera) -> ObjectTracker:
        """An online tracker of one object: ``first(depth, mask)``, then ``update(depth, mask)`` per frame."""
        return ObjectTracker(Model(mesh, self.opts.model_points), camera, self.opts)

    def track(self, video: Video, depth: DepthVideo, masks: Masks, meshes: dict[str, Mesh],
              camera: Camera) -> PoseTrack:
        if depth is None or depth.kind != "metric":
            raise ValueError("tracker=icp needs metric depth (the calibrated depth of the video)")
        if masks is None or meshes is None:
            raise ValueError("tracker=icp needs the video's masks and the objects' meshes")
        n = len(depth.depth)
        poses, valid, conf = {}, {}, {}
        for name in masks.labels:
            if name not in meshes:
                raise ValueError(f"tracker=icp: no mesh for '{name}' (meshes: {', '.join(meshes)})")
            tracker = self.follow(meshes[name], camera)
            P = np.tile(np.eye(4), (n, 1, 1))
            ok = np.zeros(n, dtype=bool)
            c = np.zeros(n)
            for t in range(n):
                mask = masks.of(name, t)
                T, c[t], ok[t] = tracker.update(depth.depth[t], mask)
                if T is not None:
                    P[t] = T
            _fill_before_first(P, ok)
            poses[name], valid[name], conf[name] = P, ok, c
        return PoseTrack(fps=float(video.fps), poses=poses, valid=valid, confidence=conf)


def _fill_before_first(P: np.ndarray, ok: np.ndarray) -> None:
    """Frames before the first registration take its pose (they are marked invalid)."""
    if ok.any() and not ok[0]:
        first = int(np.argmax(ok))
        P[:first] = P[first]
