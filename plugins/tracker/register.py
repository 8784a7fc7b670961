"""Registering one object on one RGB-D frame with open3d's point-to-plane ICP, and scoring a fit (the
search ``plugins/tracker/follow.py`` starts a track with and falls back on after a loss): the masked depth
pixels, back-projected into the camera frame, are registered to points sampled on the object's mesh (the
model, in its own frame).

* the search: ICP from the cube's 24 rotations, each turned about its vertical in three steps, started
  with the model's centre behind the observed surface; each result is scored by its agreement with the
  depth (observed points on the model, model points in front of the observed surface) and the mask (IoU
  of the model's silhouette); ties go to the orientation nearest the mesh's reference pose (where the
  stereo capture saw it), so a symmetric object is registered the same way in every video. Back after a
  loss only fits within a turn bound of the last pose count: a start whose wide first pass ends more than
  ``reach_deg`` beyond it (the fine pass turns a fit < 30 deg) is not refined further. A track's first
  registration (a video's frame 0, an episode's start) assumes the object rests as captured: the mesh's
  up within ``upright_deg`` of the reference's, every 15 deg of turn about it, preferred over any fit
  within ``tie`` of it (a closed mug's mesh fits as well upside down);
* confidence of a fit: the share of observed points within ``inlier`` of the model times the share of
  mask pixels the silhouette covers (robust to occlusion); its agreement takes off the share of the
  model's visible points in front of the observed surface (a model slid onto its own back wall fits the
  points; it cannot be where the camera sees past it).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from plugins.common.o3d import open3d
from plugins.tracker.model import (Fit, Model, backproject, orientation_hypotheses, resting_orientations,
                                   voxel_filter)
from registry import se3
from registry.artifacts import Camera

if TYPE_CHECKING:
    from plugins.tracker.icp import IcpTracker


class Registration:
    """One object's model, the camera and the options: fits of the model to a frame's points, scored, and
    the global search over orientations."""

    def __init__(self, model: Model, camera: Camera, opts: "IcpTracker.Options"):
        self.model, self.K, self.o = model, np.asarray(camera.K, dtype=np.float64), opts
        self.shape = (camera.height, camera.width)

    # -- the frame's points, ICP and its score ----------------------------------------------------------
    def observe(self, depth: np.ndarray, mask: np.ndarray):
        """The mask's depth points (eroded: edge pixels mix object and background), downsampled."""
        o3d = open3d()

        if self.o.erode_px > 0:
            core = cv2.erode(mask.astype(np.uint8), np.ones((2 * self.o.erode_px + 1,) * 2, np.uint8)) > 0
            if core.sum() >= self.o.min_pixels:
                mask = core
        pts = backproject(depth, mask, self.K)
        if len(pts) < self.o.min_pixels:
            return None
        pts = voxel_filter(pts, self.o.voxel)
        if len(pts) > self.o.max_points:
            pts = pts[:: int(np.ceil(len(pts) / self.o.max_points))]
        return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))

    # -- ICP and its score ---------------------------------------------------------------------------
    def icp(self, obs, T_cam_obj: np.ndarray, max_dist: float, iterations: int) -> np.ndarray:
        """Refined T_cam_obj: point-to-plane ICP of the observed points onto the model."""
        o3d = open3d()

        reg = o3d.pipelines.registration
        result = reg.registration_icp(
            obs, self.model.cloud, max_dist, se3.inv(T_cam_obj),
            reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=max_dist)),
            reg.ICPConvergenceCriteria(max_iteration=iterations, relative_fitness=1e-5, relative_rmse=1e-5))
        return se3.inv(np.asarray(result.transformation))

    def refine(self, obs, T_cam_obj: np.ndarray, dists: tuple[float, ...]) -> np.ndarray:
        """ICP coarse to fine over the correspondence distances ``dists``. Stages of the same distance run as
        one call with their iterations added: a call's set-up (open3d builds the model's KD-tree on every
        call) costs about as much as 20 iterations, and the defaults' last two distances are equal."""
        stages: list[list] = []
        for d in dists:
            if stages and stages[-1][0] == d:
                stages[-1][1] += self.o.iterations
            else:
                stages.append([d, self.o.iterations])
        for d, iterations in stages:
            T_cam_obj = self.icp(obs, T_cam_obj, d, iterations)
        return T_cam_obj

    def assess(self, obs, T_cam_obj: np.ndarray, mask: np.ndarray, depth: np.ndarray | None = None) -> Fit:
        pts = np.asarray(obs.points)
        in_obj = se3.apply(se3.inv(T_cam_obj), pts)
        d, j = self.tree.query(in_obj, distance_upper_bound=4 * self.o.inlier)
        near = np.isfinite(d)
        plane = np.full(len(d), np.inf)  # the residual ICP minimises: distance to the tangent plane
        plane[near] = np.abs(np.einsum("ij,ij->i", in_obj[near] - self.model.points[j[near]],
                                       self.model.normals[j[near]]))
        fitness = float((plane < self.o.inlier).mean())
        sil, (v0, u0) = self.model.silhouette_window(T_cam_obj, self.K, self.shape)
        m = np.asarray(mask, dtype=bool)
        n_mask = float(np.count_nonzero(m))
        inter = float(np.count_nonzero(sil & m[v0:v0 + sil.shape[0], u0:u0 + sil.shape[1]]))
        coverage = inter / max(n_mask, 1.0)
        iou = inter / max(n_mask + float(np.count_nonzero(sil)) - inter, 1.0)
        free = 0.0
        if depth is not None:  # model points seen in front of the observed surface cannot be there
            P = se3.apply(T_cam_obj, self.model.points)
            n_cam = self.model.normals @ T_cam_obj[:3, :3].T
            front = (np.einsum("ij,ij->i", n_cam, P) < 0) & (P[:, 2] > 1e-3)
            P = P[front]
            u = np.round(self.K[0, 0] * P[:, 0] / P[:, 2] + self.K[0, 2]).astype(int)
            v = np.round(self.K[1, 1] * P[:, 1] / P[:, 2] + self.K[1, 2]).astype(int)
            inside = (u >= 0) & (u < self.shape[1]) & (v >= 0) & (v < self.shape[0])
            if inside.any():
                seen = depth[v[inside], u[inside]]
                ok = seen > 0
                free = float((seen[ok] > P[inside, 2][ok] + 3 * self.o.inlier).mean()) if ok.any() else 0.0
        return Fit(T_cam_obj, fitness, coverage, iou, free)

    # -- a round body's turn, from its handle ------------------------------------------------------------
    def turned_to_handle(self, fit: Fit, mask: np.ndarray, step_deg: float = 2.0) -> Fit:
        """The fit turned about a round body's axis to where the handle's silhouette, where it shows beside
        the body's, best matches the mask (mask pixels it covers count for it, others against): a mug's
        turn at rest, which ICP leaves where its start put it (the handle is a tenth of the points, and
        its depth is all edge, smeared into the background, while its pixels in the mask are not). A
        handle hidden behind the body or in front of it shows nothing, and the fit is kept; of turns that
        match alike (a handle's mirror image across the view), the one nearest the fit's."""
        h = self.model.handle
        if h is None or self.o.handle_px <= 0:
            return fit
        body_outline, handle_outline = self.model.parts
        body = self.model.silhouette(fit.T_cam_obj, self.K, self.shape, body_outline)
        m = np.asarray(mask, dtype=bool)
        a = np.array([h.axis_xy[0], h.axis_xy[1], 0.0])
        turns = np.radians(np.arange(-180.0, 180.0, step_deg))
        poses, scores = [], []
        for t in turns:
            T = fit.T_cam_obj @ se3.make(np.eye(3), a) @ se3.make(Rotation.from_rotvec([0.0, 0.0, t]).as_matrix()) \
                @ se3.make(np.eye(3), -a)
            sil, (v0, u0) = self.model.silhouette_window(T, self.K, self.shape, handle_outline)
            win = (slice(v0, v0 + sil.shape[0]), slice(u0, u0 + sil.shape[1]))
            beside = sil & ~body[win]
            poses.append(T)
            scores.append(2 * np.count_nonzero(beside & m[win]) - np.count_nonzero(beside))
        scores = np.array(scores, dtype=float)
        here = int(np.argmin(np.abs(turns)))
        if scores.max() < max(scores[here], 0.0) + self.o.handle_px:
            return fit  # no handle seen beside the body, or none better placed than the fit's
        near = np.nonzero(scores >= scores.max() - 0.25 * self.o.handle_px)[0]
        k = int(near[np.argmin(np.abs(near - here))])
        return fit if k == here else Fit(poses[k], fit.fitness, fit.coverage, fit.iou, fit.free_space)

    @property
    def tree(self):
        if not hasattr(self, "_tree"):
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.model.points)
        return self._tree

    # -- the global search -------------------------------------------------------------------------------
    def register(self, obs, mask: np.ndarray, extra: list[np.ndarray] | None = None,
                 depth: np.ndarray | None = None, prefer: np.ndarray | None = None,
                 max_turn_deg: float = 180.0, resting: bool = False) -> Fit | None:
        """Global search over orientations; the best-scoring fit, its symmetric twins resolved towards
        ``prefer`` (a rotation: the last good pose's, when the track was lost) or else the reference.
        With ``prefer``, fits turned more than ``max_turn_deg`` from it are not considered. ``resting``:
        the object stands as the capture saw it (upright fits preferred, see the module's note)."""
        o3d = open3d()

        pts = np.asarray(obs.points)
        c = pts.mean(0)
        c = c + self.model.radius * 0.5 * c / np.linalg.norm(c)  # the centre lies behind the surface seen
        resting = resting and self.o.upright_deg > 0 and self.model.reference is not None
        grid = [se3.make(R, c - R @ self.model.centre) for R in self.hypotheses()]
        if resting:  # standing on the capture's support plane: the base on it, the centre under the points seen
            ref = np.asarray(self.model.reference)
            up = ref[:3, 2]
            base = c - ((c - ref[:3, 3]) @ up) * up  # c dropped onto the plane
            grid += [se3.make(R, base - R @ (self.model.centre * [1.0, 1.0, 0.0])) for R in resting_orientations(self.reference_rotation())]
        near = list(extra or []) + ([] if self.model.reference is None else [np.asarray(self.model.reference)])
        coarse = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(voxel_filter(pts, 2 * self.o.voxel)))
        bounded = prefer is not None and max_turn_deg < 180.0
        fits = []
        for T in near:
            T = self.refine(obs, T, (self.o.track_dist / 3, self.o.inlier * 2))
            fits.append(self.assess(obs, T, mask, depth))
        for T in grid:  # a grid start may be far off: a wide first pass on a sparser cloud
            T = self.icp(coarse, T, max(0.5 * self.model.radius, 4 * self.o.inlier), self.o.iterations)
            if bounded and _turn_deg(prefer, T[:3, :3]) > max_turn_deg + self.o.reach_deg:
                continue  # the fine pass turns a coarse fit far less than this: it cannot end within the bound
            T = self.icp(obs, T, self.o.inlier * 2, self.o.iterations)
            fits.append(self.assess(obs, T, mask, depth))
        if resting:
            fits = self.upright_if_close(fits)
        fits = self.polish(obs, mask, depth, fits)
        if resting:
            fits = self.upright_if_close(fits)
        if bounded:
            fits = [f for f in fits if _turn_deg(prefer, f.T_cam_obj[:3, :3]) <= max_turn_deg]
            if not fits:
                return None
        best = max(f.score for f in fits)
        if best <= 0:
            return None
        top = max(fits, key=lambda f: f.score)
        ref = prefer if prefer is not None else self.reference_rotation()
        if ref is None:
            return top
        # a symmetric object fits as well turned onto itself: of the poses that put the surface where the
        # best one does, take the one nearest the reference orientation (the same in every video) or the last
        # pose (continuity). On average (ADD-S) when the track goes on; from nothing, nearly all of it, since
        # a mug turned about its axis moves only its handle, a tenth of it, and no last pose speaks for a turn
        q = 95.0 if resting else None
        same = [f for f in fits if f.score >= best - self.o.tie
                and self.twin_distance(f.T_cam_obj, top.T_cam_obj, q) < 2 * self.o.inlier]
        return min(same, key=lambda f: Rotation.from_matrix(ref.T @ f.T_cam_obj[:3, :3]).magnitude())

    def twin_distance(self, Ta: np.ndarray, Tb: np.ndarray, q: float | None = None) -> float:
        """The mean (ADD-S), or the ``q``-th percentile, distance from the model's points at pose a to the
        nearest model point at pose b (in b's object frame, so the model's own KD-tree serves every pair)."""
        query = self.model.points[:: max(1, len(self.model.points) // 300)]
        d = self.tree.query(se3.apply(se3.inv(Tb) @ Ta, query))[0]
        return float(d.mean() if q is None else np.percentile(d, q))

    def polish(self, obs, mask, depth, fits: list[Fit]) -> list[Fit]:
        """The best few fits again from small turns about them (ICP's basin is narrower than the grid)."""
        top = sorted(fits, key=lambda f: -f.score)[: self.o.polish_top]
        axes = np.vstack([np.eye(3), -np.eye(3)])
        out = list(fits)
        for f in top:
            c = f.T_cam_obj[:3, :3] @ self.model.centre + f.T_cam_obj[:3, 3]
            for deg, refine in ((self.o.polish_deg, True), (self.o.polish_deg / 3, False)):
                # turned about the object's centre; the small turns are scored as they are (ICP's
                # point-to-plane optimum can sit beside the pose that explains the silhouette best)
                for R in Rotation.from_rotvec(np.deg2rad(deg) * axes).as_matrix():
                    T = se3.make(R @ f.T_cam_obj[:3, :3], R @ (f.T_cam_obj[:3, 3] - c) + c)
                    if refine:
                        T = self.icp(obs, T, self.o.inlier * 3, self.o.iterations)
                    out.append(self.assess(obs, T, mask, depth))
        return out

    def upright_if_close(self, fits: list[Fit]) -> list[Fit]:
        """The upright fits, if the best of them scores within ``tie`` of the best of all; else all."""
        up = self.reference_rotation()[:, 2]
        cos = np.cos(np.radians(self.o.upright_deg))
        upright = [f for f in fits if f.T_cam_obj[:3, 2] @ up >= cos]
        if upright and max(f.score for f in upright) >= max(f.score for f in fits) - self.o.tie:
            return upright
        return fits

    def hypotheses(self) -> np.ndarray:
        if not hasattr(self, "_hyp"):
            self._hyp = orientation_hypotheses(self.o.spins)
        return self._hyp

    def reference_rotation(self) -> np.ndarray | None:
        return None if self.model.reference is None else np.asarray(self.model.reference)[:3, :3]



def _turn_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.degrees(Rotation.from_matrix(Ra.T @ Rb).magnitude()))
