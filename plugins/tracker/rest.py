"""An object at rest is held where it was registered: the tracker's memory of its first registration.

Frame to frame, ICP follows the calibrated depth's per-frame errors along whatever the view leaves open
(a mug's turn about its axis with the handle hidden), so a static object's track drifts: align's blue
mug turned 36-42 deg in its first 8 frames while none of its pixels changed. The rule: an object none of
whose pixels moved has not moved. Against the frame of its first registration (the anchor, not the
frame before, so that a slow start adds up), the object is still at rest when its mask shows almost no
pixel the anchor's did not (an occluder, the gripper or the other object, only takes pixels away) and
the depth of the pixels both show is unchanged; while at rest the tracker keeps the registered pose (and
when too little of it is in view to tell, the frame is invalid, the object still at rest: ICP on a sliver
slid align's covered mug 3 cm).
Where pixels did change (an occluder's edge, a shadow), the frame is tracked, and the object stays at
rest unless its centre is tracked ``rest_move`` away. Only until it first moves: a pose tracked in
motion lags the object, and ICP's later frames settle it (holding the pose where place's mug came to
rest left it 40-140 deg off, against 4-6 deg)."""
from __future__ import annotations

import cv2
import numpy as np


class Anchor:
    """The registered frame's mask and the last still frame's depth, and whether a frame shows the object
    unmoved."""

    def __init__(self, new_share: float, depth_tol: float, min_visible: float, erode_px: int):
        self.new_share, self.depth_tol, self.min_visible = new_share, depth_tol, min_visible
        self.kernel = np.ones((2 * erode_px + 1,) * 2, np.uint8) if erode_px > 0 else None
        self.T: np.ndarray | None = None
        self.confidence = 0.0
        self.mask: np.ndarray | None = None
        self.depth: np.ndarray | None = None

    def set(self, fit, mask: np.ndarray, depth: np.ndarray) -> None:
        """The first registration: its pose and confidence, and the pixels later frames are judged against."""
        self.T, self.confidence = fit.T_cam_obj, fit.confidence
        self.mask = mask.astype(bool).copy()
        self.depth = np.where(self.mask, depth, 0.0)

    def state(self, mask: np.ndarray, depth: np.ndarray) -> str:
        """``still`` (few new pixels, enough in view, the same depth where both show it), ``hidden``
        (nothing new, too little in view to tell) or ``changed``."""
        if self.new_share <= 0 or self.mask is None:
            return "changed"
        m = mask.astype(bool)
        area = float(self.mask.sum())
        if area == 0 or (m & ~self.mask).sum() > self.new_share * area:
            return "changed"
        if m.sum() < self.min_visible * area:
            return "hidden"
        both = m & self.mask
        if self.kernel is not None:  # edge pixels mix the object's depth with what lies behind it
            core = cv2.erode(both.astype(np.uint8), self.kernel) > 0
            both = core if core.any() else both
        z_now, z_then = np.asarray(depth)[both], self.depth[both]
        ok = (z_now > 0) & (z_then > 0)
        # the median change, not the change's median size: the depth's per-pixel noise (~4-8 mm between
        # frames) cancels, a move towards or away from the camera does not
        if not ok.any() or abs(float(np.median(z_now[ok] - z_then[ok]))) > self.depth_tol:
            return "changed"
        self.refresh(m, depth)
        return "still"

    def refresh(self, mask: np.ndarray, depth: np.ndarray) -> None:
        """The depth of a frame at rest where it shows the object, the next one's reference: the depth
        against the frame before, as a video's calibrated frames sit ~8 mm off its first, the captured
        depth (the mask, against the registered frame's, still adds up a slow start). Where an occluder
        hides the object, the depth it was last seen at stays."""
        seen = mask.astype(bool) & self.mask
        self.depth[seen] = np.asarray(depth)[seen]
