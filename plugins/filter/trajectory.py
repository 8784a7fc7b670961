"""filter=trajectory: automatic rejection of bad demonstrations from their pose trajectories alone.

The seed rejects by hand and names automatic filtering from trajectories as future work; these are the
checks a person makes when looking at the tracks: the object jumps (teleports or the tracker lost it), the
target moves (it must stay still), the track is mostly invalid, or the final pose disagrees with where
the other demonstrations end (stopped short, or the wrong final pose).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from registry import se3
from registry.artifacts import Demo, FilterVerdict, PoseTrack, Prompts
from registry.contracts import FilterPlugin
from registry.options import check


def step_sizes(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame translation (m) and rotation (deg) steps of a pose track."""
    dt = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    R = T[:, :3, :3]
    cos = (np.einsum("tij,tij->t", R[:-1], R[1:]) - 1) / 2
    dr = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return dt, dr


def final_pose_outliers(finals: np.ndarray, trans_tol: float, rot_tol_deg: float) -> list[str]:
    """Reason per final pose ("" if it agrees with the consensus: the medoid of all final poses)."""
    n = len(finals)
    cost = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            dt, dr = se3.distance(finals[i], finals[j])
            cost[i, j] = dt / trans_tol + np.degrees(dr) / rot_tol_deg
    medoid = finals[int(np.argmin(np.median(cost, axis=1)))]
    reasons = []
    for T in finals:
        dt, dr = se3.distance(T, medoid)
        if dt > trans_tol:
            reasons.append(f"final pose {dt * 100:.1f} cm from the consensus")
        elif np.degrees(dr) > rot_tol_deg:
            reasons.append(f"final pose {np.degrees(dr):.0f} deg from the consensus")
        else:
            reasons.append("")
    return reasons


class TrajectoryFilter(FilterPlugin):
    version = "2"

    @dataclass(frozen=True)
    class Options:
        max_step_m: float = 0.06  # per frame at 32 fps; the puppet moves up to ~3.5 cm, a jump is 10-20 cm
        max_step_deg: float = 20.0
        target_still_m: float = 0.02
        min_valid: float = 0.9  # share of frames the tracker must have
        final_tol_m: float = 0.03  # from the consensus final pose
        final_tol_deg: float = 20.0

        def __post_init__(self):
            for k in ("max_step_m", "max_step_deg", "target_still_m", "final_tol_m", "final_tol_deg"):
                check(getattr(self, k) > 0, k, f"must be > 0, got {getattr(self, k)}")
            check(0.0 <= self.min_valid <= 1.0, "min_valid", f"must be in [0, 1], got {self.min_valid}")

    def judge(self, demos: list[Demo], tracks: list[PoseTrack], prompts: Prompts, task: dict) -> FilterVerdict:
        reasons = []
        for demo, track in zip(demos, tracks):
            reasons.append(self._single(demo, track, prompts.target))
        finals = np.stack([d.T_target_grasp[-1] for d in demos])
        for i, r in enumerate(final_pose_outliers(finals, self.opts.final_tol_m, self.opts.final_tol_deg)):
            if not reasons[i] and r:
                reasons[i] = r
        return FilterVerdict(keep=[not r for r in reasons], reasons=reasons)

    def _single(self, demo: Demo, track: PoseTrack, target_name: str) -> str:
        names = list(track.poses)
        valid = np.mean([track.valid[n].mean() for n in names])
        if valid < self.opts.min_valid:
            return f"tracking valid in only {valid:.0%} of frames"
        dt, dr = step_sizes(demo.T_target_grasp)
        if dt.max() > self.opts.max_step_m:
            return f"object jumps {dt.max() * 100:.1f} cm in one frame"
        if dr.max() > self.opts.max_step_deg:
            return f"object turns {dr.max():.0f} deg in one frame"
        if target_name not in track.poses:
            raise ValueError(f"filter=trajectory: the track has no target '{target_name}' "
                             f"(it has {', '.join(names)})")
        target = track.poses[target_name][track.valid[target_name]]
        drift = np.linalg.norm(target[:, :3, 3] - target[0, :3, 3], axis=1).max()
        if drift > self.opts.target_still_m:
            return f"target moves {drift * 100:.1f} cm"
        return ""
