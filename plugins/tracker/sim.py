"""tracker=sim: both objects' poses in the camera frame read from a sim video's hidden truth, resampled
at the video's own frame times, with small noise; of each mesh's own frame, where the mesh's truth says
where that frame sits on the object (a reconstructed mesh)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from plugins.sim.replay import camera_track, frame_states, mesh_offset, require_truth
from registry import se3
from registry.artifacts import Camera, DepthVideo, Masks, Mesh, PoseTrack, Video
from registry.contracts import TrackerPlugin
from registry.options import check


class SimTracker(TrackerPlugin):
    version = "3"

    @dataclass(frozen=True)
    class Options:
        noise_t: float = 0.002  # metres (norm std of the translation noise)
        noise_r_deg: float = 1.0  # degrees (norm std of the rotation noise)
        seed: int = 0

        def __post_init__(self):
            check(self.noise_t >= 0, "noise_t", f"must be >= 0, got {self.noise_t}")
            check(self.noise_r_deg >= 0, "noise_r_deg", f"must be >= 0, got {self.noise_r_deg}")

    def track(self, video: Video, depth: DepthVideo | None, masks: Masks | None, meshes: dict[str, Mesh] | None,
              camera: Camera | None) -> PoseTrack:
        tr = require_truth(video, "tracker=sim")
        o = self.opts
        noise_r = np.deg2rad(o.noise_r_deg)
        _, g, tg, effects = frame_states(video)
        if camera is not None and camera.T_world_cam is not None:
            tr = {**tr, "T_world_cam": camera.T_world_cam}
        T_cam_world = np.stack([se3.inv(T) for T in camera_track(tr, effects)])  # the camera may move
        rng = np.random.default_rng(np.random.SeedSequence([o.seed, int(video.scene), int(tr.get("seed", 0))]))
        task = tr["task"]
        poses, valid = {}, {}
        for role, track in (("grasp", g), ("target", tg)):
            P = T_cam_world @ track
            n = len(P)
            # noise about the object's own origin: rotation left-composed, translation added
            Rn = Rotation.from_rotvec(rng.normal(scale=noise_r / np.sqrt(3), size=(n, 3))).as_matrix()
            P[:, :3, :3] = Rn @ P[:, :3, :3]
            P[:, :3, 3] += rng.normal(scale=o.noise_t / np.sqrt(3), size=(n, 3))
            name = task[role]["name"]
            offset = mesh_offset((meshes or {}).get(name))
            if offset is not None:  # poses of the mesh's own frame
                P = P @ offset
            poses[name] = P
            valid[name] = np.ones(n, dtype=bool)
        return PoseTrack(fps=float(video.fps), poses=poses, valid=valid, truth=video.truth)
