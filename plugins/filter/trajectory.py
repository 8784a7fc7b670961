"""filter=trajectory: automatic rejection of bad demonstrations from their pose tracks and meshes alone.

The seed rejects by hand and names automatic filtering from trajectories as future work; these are the
checks a person makes when looking at the tracks: the object jumps (teleports or the tracker lost it), the
target moves (it must stay still; so does everything when the camera moves), the track is mostly invalid
or is lost at the end (the object no longer looks like its mesh: it morphed), the two meshes overlap away
from where the demonstration ends (it passed through), or the final pose disagrees with where the other
demonstrations end (stopped short, or the wrong final pose).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from registry import se3, symmetry
from registry.artifacts import Demo, FilterVerdict, Mesh, PoseTrack, Prompts
from registry.contracts import FilterPlugin
from registry.options import check


def step_sizes(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame translation (m) and rotation (deg) steps of a pose track."""
    dt = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    R = T[:, :3, :3]
    cos = (np.einsum("tij,tij->t", R[:-1], R[1:]) - 1) / 2
    dr = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    return dt, dr


def frame_gaps(demo: Demo) -> np.ndarray:
    """Video frames between a demo's consecutive poses: after a stretch the tracker lost, the next pose
    comes many frames on (``Demo.frames``)."""
    n = len(demo.T_target_grasp)
    return np.diff(demo.frames).astype(float) if demo.frames is not None else np.ones(max(n - 1, 0))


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


STILL_WINDOW = 11  # frames (at 32 fps)


class Inside:
    """How deep points are inside a mesh (0 outside): a Euclidean distance transform of the mesh's filled
    voxels (trimesh), looked up at the nearest voxel."""

    def __init__(self, mesh: Mesh, pitch: float = 0.004):
        vox = mesh.to_trimesh().voxelized(pitch).fill()
        self.depth = ndimage.distance_transform_edt(vox.matrix) * pitch
        self.T_vox_mesh = np.linalg.inv(vox.transform)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        ijk = np.round(se3.apply(self.T_vox_mesh, points)).astype(int)
        ok = np.all((ijk >= 0) & (ijk < self.depth.shape), axis=1)
        out = np.zeros(len(points))
        out[ok] = self.depth[tuple(ijk[ok].T)]
        return out


class Overlap:
    """Per frame, the share of either mesh's points inside the other's solid (the larger of the two; thin
    parts such as a bowl's wall or a rack's pole show as the other's share). The solids are built once
    per mesh pair and serve every demonstration."""

    def __init__(self, grasp: Mesh, target: Mesh, n: int = 400):
        rng = np.random.default_rng(0)
        self.pg, self.pt = (m.to_trimesh().sample(n, seed=rng) for m in (grasp, target))
        self.in_t, self.in_g = Inside(target), Inside(grasp)

    def __call__(self, T_cam_grasp: np.ndarray, T_cam_target: np.ndarray) -> np.ndarray:
        out = []
        for Tg, Tt in zip(T_cam_grasp, T_cam_target):
            T_t_g = se3.inv(Tt) @ Tg
            out.append(max((self.in_t(se3.apply(T_t_g, self.pg)) > 0).mean(),
                           (self.in_g(se3.apply(se3.inv(T_t_g), self.pt)) > 0).mean()))
        return np.array(out)


class TrajectoryFilter(FilterPlugin):
    version = "5"

    @dataclass(frozen=True)
    class Options:
        max_step_m: float = 0.06  # per frame at 32 fps; the puppet moves up to ~3.5 cm, a jump is 10-20 cm
        max_step_deg: float = 20.0  # ... a turn counts only where it moves the surface (with meshes):
        turn_surface_m: float = 0.01  # a tracker's flip between the indistinguishable turns of a near-round
                                      # object moves the surface by millimetres, a real turn of 20 deg by cm
        target_still_m: float = 0.02
        near_target_m: float = 0.05  # ... judged only while the grasped object is farther from the target
        min_valid: float = 0.9  # share of frames the tracker must have
        min_valid_end: float = 0.5  # ... and of the last fifth (a morphed object is lost and stays lost)
        final_tol_m: float = 0.03  # from the consensus final pose
        final_tol_deg: float = 20.0
        pass_through: float = 0.05  # share of points inside the other object ...
        pass_through_away_m: float = 0.05  # ... while this far from the demo's own end (there they may)

        def __post_init__(self):
            for k in ("max_step_m", "max_step_deg", "turn_surface_m", "target_still_m", "final_tol_m", "final_tol_deg",
                      "pass_through", "pass_through_away_m", "near_target_m"):
                check(getattr(self, k) > 0, k, f"must be > 0, got {getattr(self, k)}")
            for k in ("min_valid", "min_valid_end"):
                check(0.0 <= getattr(self, k) <= 1.0, k, f"must be in [0, 1], got {getattr(self, k)}")

    def judge(self, demos: list[Demo], tracks: list[PoseTrack], prompts: Prompts, task: dict,
              meshes: dict[str, Mesh] | None) -> FilterVerdict:
        pair = (meshes[prompts.grasp], meshes[prompts.target]) if meshes and prompts.grasp in meshes \
            and prompts.target in meshes else None
        points = pair[0].to_trimesh().sample(300, seed=np.random.default_rng(1)) if pair else None
        centre = pair[1].to_trimesh().centroid if pair else np.zeros(3)
        reasons = [self._single(demo, track, prompts.target, self._apart(track, pair, prompts), points, centre)
                   for demo, track in zip(demos, tracks)]
        finals = np.stack([d.T_target_grasp[-1] for d in demos])
        for i, r in enumerate(final_pose_outliers(finals, self.final_tol(task), self.opts.final_tol_deg)):
            if not reasons[i] and r:
                reasons[i] = r
        if meshes and prompts.grasp in meshes and prompts.target in meshes:
            for i, r in enumerate(self._pass_through(tracks, meshes[prompts.grasp], meshes[prompts.target],
                                                     prompts.grasp, prompts.target)):
                if not reasons[i] and r:
                    reasons[i] = r
        return FilterVerdict(keep=[not r for r in reasons], reasons=reasons)

    def final_tol(self, task: dict) -> float:
        """How far from the consensus a demo may end: ``final_tol_m``, or the task's ``demo_tol_m`` where
        it declares a tighter one. No default task does: align at 1.5 cm (its rim's tolerance) kept two
        demos fewer and did worse (docs/design-notes.md, align)."""
        own = (task or {}).get("demo_tol_m")
        return self.opts.final_tol_m if own is None else min(self.opts.final_tol_m, float(own))

    def _pass_through(self, tracks: list[PoseTrack], grasp: Mesh, target: Mesh, gname: str,
                      tname: str) -> list[str]:
        """The grasped object may end inside the target's (reconstructed, perhaps filled) mesh, as a mug
        in a machine or a bowl in a bowl; away from that end the two may not overlap."""
        lap_of = Overlap(grasp, target)
        out = []
        for t in tracks:
            Tg, Tt = t.poses[gname][::2], t.poses[tname][::2]
            lap = lap_of(Tg, Tt)
            rel = np.einsum("tij,tjk->tik", np.linalg.inv(Tt), Tg)
            away = np.linalg.norm(rel[:, :3, 3] - rel[-1, :3, 3], axis=1) > self.opts.pass_through_away_m
            ok = away & (t.valid[gname] & t.valid[tname])[::2]
            worst = lap[ok].max() if ok.any() else 0.0
            out.append(f"overlaps the target by {worst:.0%} of its points on the way" if worst > self.opts.pass_through
                       else "")
        return out

    def _apart(self, track: PoseTrack, pair: tuple[Mesh, Mesh] | None, prompts: Prompts) -> np.ndarray | None:
        """Frames where the grasped object keeps ``near_target_m`` from the target's surface: on the
        others it may hide part of the target, and its track may shift by centimetres (a rail hidden by
        the hanger hung on it); None without meshes."""
        if pair is None:
            return None
        from scipy.spatial import cKDTree

        rng = np.random.default_rng(0)
        pg, pt = (m.to_trimesh().sample(300, seed=rng) for m in pair)
        tree = cKDTree(pt)
        Tg, Tt = track.poses[prompts.grasp], track.poses[prompts.target]
        rel = np.einsum("tij,tjk->tik", np.linalg.inv(Tt), Tg)
        gap = np.array([tree.query(se3.apply(T, pg))[0].min() for T in rel])
        return gap > self.opts.near_target_m

    def _single(self, demo: Demo, track: PoseTrack, target_name: str, apart: np.ndarray | None = None,
                points: np.ndarray | None = None, centre: np.ndarray = np.zeros(3)) -> str:
        names = list(track.poses)
        valid = np.mean([track.valid[n].mean() for n in names])
        if valid < self.opts.min_valid:
            return f"tracking valid in only {valid:.0%} of frames"
        tail = min(track.valid[n][-max(len(track.valid[n]) // 5, 1):].mean() for n in names)
        if tail < self.opts.min_valid_end:
            return f"tracking valid in only {tail:.0%} of the last fifth (the object changed?)"
        T = demo.T_target_grasp
        dt, dr = step_sizes(T)
        gap = frame_gaps(demo)  # over a stretch the tracker lost, the object moved on
        dt, dr = dt / gap, dr / gap
        if dt.max() > self.opts.max_step_m:
            return f"object jumps {dt.max() * 100:.1f} cm in one frame"
        turns = [k for k in np.flatnonzero(dr > self.opts.max_step_deg)  # with meshes: the turns the surface shows
                 if points is None or symmetry.surface_distance(T[k], T[k + 1], points) > self.opts.turn_surface_m * gap[k]]
        if turns:
            return f"object turns {dr[turns].max():.0f} deg in one frame"
        if target_name not in track.poses:
            raise ValueError(f"filter=trajectory: the track has no target '{target_name}' "
                             f"(it has {', '.join(names)})")
        seen = track.valid[target_name] & (apart if apart is not None else True)
        # the body's centre, not the mesh's origin: a track flipped over a still mug (its origin at the
        # base) moves its origin by the mug's height and the body not at all, and the demo, taken against
        # the target's first pose, does not see it
        Tt = track.poses[target_name][seen]
        target = Tt[:, :3, :3] @ centre + Tt[:, :3, 3]
        if len(target) < 2:
            return ""
        # a median over a third of a second: the tracker's jitter on a still target is not motion
        target = ndimage.median_filter(target, size=(min(STILL_WINDOW, len(target)), 1), mode="nearest")
        drift = np.linalg.norm(target - target[0], axis=1).max()
        if drift > self.opts.target_still_m:
            return f"target moves {drift * 100:.1f} cm"
        return ""
