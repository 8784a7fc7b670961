"""One object tracked through RGB-D frames (``tracker=icp``'s work, offline over a video and online in
the rollout): registered on its first frame (``plugins/tracker/register.py``), then followed frame to frame.

* tracking: ICP from the previous pose (and a constant-velocity prediction), coarse then fine. ICP slides
  along what a view leaves open (a mug's turn with the handle hidden), so the expected orientation,
  settled by a short ICP, is kept unless a turn fits clearly better; no fit turned more than
  ``max_turn_deg`` in one frame is taken. Tracking picks its fit by its agreement (confidence less the
  model seen in front of the surface);
* loss: below ``min_confidence`` the track is lost: re-registration is tried at once, and the frame is
  invalid if that fails too.
"""
from __future__ import annotations

import numpy as np

from plugins.tracker.model import Fit, Model, turned_deg
from plugins.tracker.register import Registration
from registry import se3
from registry.artifacts import Camera


class ObjectTracker(Registration):
    """Tracks one object through RGB-D frames, one ``update`` per frame (the rollout's online use)."""

    def __init__(self, model: Model, camera: Camera, opts):
        super().__init__(model, camera, opts)
        self.T: np.ndarray | None = None  # the last good pose (T_cam_obj)
        self.T_before: np.ndarray | None = None  # the good pose before it (a constant-velocity guess)
        self.lost_frames = 0

    # -- one frame -----------------------------------------------------------------------------------
    def update(self, depth: np.ndarray, mask: np.ndarray, guess: np.ndarray | None = None
               ) -> tuple[np.ndarray | None, float, bool]:
        """(T_cam_obj, confidence, valid) on this frame; ``guess`` is a pose the caller expects (a robot
        knows where its hand took the object), tried first. An invalid frame returns the last good pose."""
        if self.T is None:  # never registered yet: a global search, but not on every frame
            if self.lost_frames % self.o.retry_every == 0:
                return self.first(depth, mask)
            self.lost_frames += 1
            return None, 0.0, False
        obs = self.observe(depth, mask)
        if obs is None:
            self.lost_frames += 1
            return self.T, 0.0, False
        fit = self.follow(obs, mask, guess, depth)
        confident = fit is not None and fit.confidence >= self.o.min_confidence
        retry = self.lost_frames % self.o.retry_every == 0  # a global search is dear: not on every lost frame
        # back after a loss, the object has moved on unseen: ICP from where it was last seen can settle
        # on a wrong optimum that fits the points (a mug slid onto its own back wall), so a registration
        # is tried as well, and the better-scoring of the two taken
        if (not confident and retry) or (confident and self.lost_frames > 0):
            # a real object turns only so far between frames: a twin beyond that is not it
            bound = min(180.0, self.o.max_turn_deg * (self.lost_frames + 1))
            again = self.register(obs, mask, extra=[self.T], depth=depth, prefer=self.T[:3, :3],
                                  max_turn_deg=bound)
            if again is not None and ((fit is None or again.confidence > fit.confidence) if not confident else
                                      again.confidence >= self.o.min_confidence and again.score > fit.score):
                fit = again
        if fit is None or fit.confidence < self.o.min_confidence:
            self.lost_frames += 1
            self.T_before = None
            return self.T, 0.0 if fit is None else fit.confidence, False
        # the first good frame after a loss has no velocity to go by (nor an orientation to keep)
        self.T_before = None if self.lost_frames else self.T
        self.T, self.lost_frames = fit.T_cam_obj, 0
        return self.T, fit.confidence, True


    def first(self, depth: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray | None, float, bool]:
        """Register from scratch on this frame (the start of a video or of an episode); a mug's turn from
        its handle where the handle shows."""
        obs = self.observe(depth, mask)
        fit = None if obs is None else self.register(obs, mask, depth=depth, resting=True)
        if fit is None or fit.confidence < self.o.min_confidence:
            self.lost_frames += 1
            return None, 0.0 if fit is None else fit.confidence, False
        fit = self.turned_to_handle(fit, mask)
        self.T, self.lost_frames = fit.T_cam_obj, 0
        return self.T, fit.confidence, True


    # -- frame to frame ----------------------------------------------------------------------------------
    def follow(self, obs, mask: np.ndarray, guess: np.ndarray | None = None, depth: np.ndarray | None = None) -> Fit:
        """ICP from the caller's guess, else from the pose a constant velocity predicts and from the last
        pose; once the track has settled, the expected orientation held where the view leaves it open."""
        if guess is not None:
            starts = [guess]
        else:
            starts = [self.T] if self.T_before is None else [self.T @ se3.inv(self.T_before) @ self.T, self.T]
        fits = []
        for T in starts:
            T = self.refine(obs, T, (self.o.track_dist, self.o.track_dist / 3, self.o.inlier * 2))
            fits.append(self.assess(obs, T, mask, depth))
        best = max(fits, key=lambda f: f.agreement)
        if self.o.hold_tie <= 0 or (guess is None and self.T_before is None):
            return best  # nothing to expect: just registered, or back after a loss
        held = self.held(obs, mask, depth, starts, best)
        return self.least_turned(fits + held, held, (self.T if guess is None else guess)[:3, :3], starts[0][:3, :3])

    def held(self, obs, mask, depth, starts: list[np.ndarray], best: Fit) -> list[Fit]:
        """ICP slides along what the view leaves open (a mug's turn about its axis with the handle
        hidden): each expected orientation, put where the best fit has the object's centre and settled
        by a short ICP."""
        out = []
        for T0 in starts:
            R0 = T0[:3, :3]
            centre = best.T_cam_obj[:3, :3] @ self.model.centre + best.T_cam_obj[:3, 3]
            T = self.icp(obs, se3.make(R0, centre - R0 @ self.model.centre), self.o.inlier * 2, self.o.hold_iterations)
            out.append(self.assess(obs, T, mask, depth))
        return out

    def least_turned(self, fits: list[Fit], held: list[Fit], R_last: np.ndarray, R_pred: np.ndarray) -> Fit:
        """Of the fits about as good as the best (within ``hold_tie``), the one turned least from the
        prediction: a real turn fits visibly better and is taken. No fit turned more than
        ``max_turn_deg`` from the last pose (or the caller's guess) counts (a puppet or a hand at 32 fps
        turns 1 to 4 deg a frame): a bigger turn is ICP sliding, and a real flip is lost and registered
        again."""
        plausible = [f for f in fits if turned_deg(f, R_last) <= self.o.max_turn_deg] or held
        top = max(f.agreement for f in plausible)
        return min((f for f in plausible if f.agreement >= top - self.o.hold_tie), key=lambda f: turned_deg(f, R_pred))
