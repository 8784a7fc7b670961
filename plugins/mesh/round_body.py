"""A round body in the seen points of ``mesh=stereo`` and ``mesh=rgbd`` (mesh frame, z up from the support
plane): circles fitted to horizontal slices give a body of revolution's axis (``round_axis_x``), a round body
beside a handle (``body_circles``, a mug's), and the axis a mesh's origin sits on (``body_axis_y``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ROUND_BAND = 0.01  # metres: the height of the slices a round body's circles are fitted to
ROUND_TOL = 0.003  # metres: a point this near a slice's circle is on it (a mug's handle is not)
ROUND_RMS = 0.0015  # metres: the largest RMS of the points on it, for the slice to count as round ...
ROUND_ON = 0.7  # ... the least share of the slice's points on it ...
ROUND_ARC_DEG = 100.0  # ... and the least angle of the circle they span
ROUND_SLICES = 0.9  # the share of slices that must be round: a body of revolution (a mug's handle is not)


def circle_fit(xy: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """The least-squares circle through 2-D points (Kasa's algebraic fit), refitted on the points within
    ``ROUND_TOL`` of it so that a mug's handle does not pull it: centre, radius, and which points are on it."""
    on = np.ones(len(xy), dtype=bool)
    for _ in range(3):
        A = np.column_stack([xy[on], np.ones(on.sum())])
        sol = np.linalg.lstsq(A, (xy[on] ** 2).sum(axis=1), rcond=None)[0]
        c = 0.5 * sol[:2]
        r = float(np.sqrt(max(sol[2] + c @ c, 0.0)))
        on = np.abs(np.linalg.norm(xy - c, axis=1) - r) <= ROUND_TOL
        if on.sum() < 3:
            break
    return c, r, on


def arc_deg(xy: np.ndarray, c: np.ndarray) -> float:
    """The angle (deg) of the circle about ``c`` that the points span: 360 less the widest empty gap."""
    ang = np.sort(np.degrees(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0])))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 360.0]))
    return float(360.0 - gaps.max())


def round_axis_x(local: np.ndarray) -> float | None:
    """x of a round body's vertical axis, or None when it is not round: the seen side of a cylinder, cup or
    bowl is an arc in each horizontal slice, and the mirror plane of its back belongs at the arc's centre.
    The silhouette's edge points lie in front of that centre (the mask's eroded edge and a circle's slant
    there put them 1-2 cm forward on a 3 cm radius), so the mirror through them squashed round bodies, and
    a squashed one is not recognised as symmetric about its axis. A slice counts when most of its points
    lie on a circle (``ROUND_ON``, ``ROUND_RMS``) whose diameter is about their width and whose arc they
    span for ``ROUND_ARC_DEG`` or more; nearly every slice must (``ROUND_SLICES``): a mug's body is round
    but its handle is not, and its mesh registered 9 deg off with the mirror through the body's axis."""
    z = local[:, 2]
    bands = np.arange(z.min() + ROUND_BAND, z.max() - ROUND_BAND, ROUND_BAND)  # the rims apart
    xs = []
    for lo in bands:
        xy = local[(z >= lo) & (z < lo + ROUND_BAND), :2]
        if len(xy) < 30:
            continue
        c, r, on = circle_fit(xy)
        if on.sum() < max(ROUND_ON * len(xy), 3):
            continue
        rms = float(np.sqrt(np.mean((np.linalg.norm(xy[on] - c, axis=1) - r) ** 2)))
        width = float(np.ptp(xy[on, 1]))
        if rms <= ROUND_RMS and arc_deg(xy[on], c) >= ROUND_ARC_DEG and 0.8 <= 2 * r / max(width, 1e-9) <= 1.35:
            xs.append(c[0])
    return float(np.median(xs)) if len(xs) >= max(ROUND_SLICES * len(bands), 2) else None


BODY_ON = 0.6  # a slice whose circle holds this share of its points (a mug's handle takes the rest) ...
BODY_RMS = 0.002  # ... within this RMS (metres; stereo points are noisier than the RGB-D ones) ...
BODY_ARC_DEG = 75.0  # ... over at least this arc ...
BODY_SLICES = 0.5  # ... in at least this share of the slices: a round body, with a handle or without
BODY_HOLDS = 0.7  # the share of the seen points within its circles, for the body to be mirrored about its axis
BODY_STEP = 0.25  # and the most its radius changes from one slice to the next, as a share of its median
HANDLE_OUT = 0.01  # a handle: points this far (m) beyond the body's circles ...
HANDLE_SHARE = 0.02  # ... at least this share of the seen points (mugs: 7-8% beyond 6 mm; stack's bowl: none past 7 mm)


@dataclass(frozen=True)
class BodyCircles:
    """A round body's vertical axis (mesh frame) and its radius at each slice's height."""

    x: float
    y: float
    heights: np.ndarray  # the slices' mid-heights (m), rising
    radii: np.ndarray

    def holds(self, local: np.ndarray) -> bool:
        """Whether the object is this body and a handle: most of its points within the circles, whose
        radius changes little from slice to slice (a book's edges fit circles, of radii jumping 1.3 -> 2.9 cm),
        and a few well beyond them. Without a handle (stack's flared blue bowl, refused by ``round_axis_x``)
        the rim mirror stays: mirrored about its axis the bowl's Chamfer fell 6.0 -> 4.3 mm, but its track
        as a still target wandered 2.5-3.3 cm and stack's filter kept none of its demos."""
        smooth = np.abs(np.diff(self.radii)).max() <= BODY_STEP * np.median(self.radii)
        handle = self.beyond(local) > HANDLE_OUT
        return bool(smooth and self.contains(local, 2 * ROUND_TOL).mean() >= BODY_HOLDS
                    and handle.mean() >= HANDLE_SHARE)

    def beyond(self, points: np.ndarray) -> np.ndarray:
        """How far (m) each point lies outside the body's circle at its height (negative inside)."""
        r = np.interp(points[:, 2], self.heights, self.radii)
        return np.hypot(points[:, 0] - self.x, points[:, 1] - self.y) - r

    def contains(self, points: np.ndarray, voxel: float) -> np.ndarray:
        """Which points lie within the body (its radius at their height, interpolated; a voxel's slack)."""
        return self.beyond(points) <= 0.5 * voxel


def body_circles(local: np.ndarray) -> BodyCircles | None:
    """A round body, a mug's with its handle too, in the mesh frame: the median centre of the horizontal
    slices' circles (each fitted on the points near it, so a handle does not pull it) and each slice's
    radius; None when the object is not round. Its y (across the view) is the mesh's origin
    (``body_axis_y``); its x, the plane a mug's body is mirrored about: a handle in profile spoils too
    many slices for ``round_axis_x``, and the mirror through the silhouette's edges (one of them the
    handle's) cut the seen inner back wall away, so the mug's far side was a 4 cm shell behind the near
    one, open at the bottom (place's mug 1.6 cm short of its back below the handle), and it fitted the
    camera's mask better upside down."""
    local = local[local[:, 2] > -0.01]
    z = local[:, 2]
    bands = np.arange(z.min() + ROUND_BAND, z.max() - ROUND_BAND, ROUND_BAND)
    found = []  # (mid-height, centre, radius) of each slice that is one circle but for a handle
    for lo in bands:
        xy = local[(z >= lo) & (z < lo + ROUND_BAND), :2]
        if len(xy) < 30:
            continue
        c, r, on = circle_fit(xy)
        if on.sum() < max(BODY_ON * len(xy), 3):
            continue
        rms = float(np.sqrt(np.mean((np.linalg.norm(xy[on] - c, axis=1) - r) ** 2)))
        if rms <= BODY_RMS and arc_deg(xy[on], c) >= BODY_ARC_DEG:
            found.append((lo + 0.5 * ROUND_BAND, c, r))
    if len(found) < max(BODY_SLICES * len(bands), 2):
        return None
    h = np.array([f[0] for f in found])
    c = np.median(np.array([f[1] for f in found]), axis=0)
    # the lowest and highest slices stand for the body down to the table and up to its rim
    h = np.concatenate([[0.0], h, [z.max()]])
    r = np.array([f[2] for f in found])
    return BodyCircles(float(c[0]), float(c[1]), h, np.concatenate([r[:1], r, r[-1:]]))


def body_axis_y(local: np.ndarray) -> float | None:
    """y (across the view) of a round body's vertical axis, a mug's with its handle too, in the mesh frame;
    None when the object is not round. The footprint's centre is pulled sideways by a handle seen in
    profile (by half its length: 1.7 cm on the mugs, so a mug tracked turned half round was believed 3.4 cm
    from where it was). Along the view the footprint's centre is as near the axis as the circles' (both
    within 0.4 cm on the mugs; the mirror plane was 1.9 cm in front of it)."""
    body = body_circles(local)
    return None if body is None else body.y
