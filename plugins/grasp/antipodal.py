"""Antipodal grasp sampling on the object's mesh, filtered by the gripper's collision spheres.

1. Sample surface points with their (outward) face normals; cast a ray along -normal to the opposite
   surface. A pair is antipodal when the line joining the points lies inside both friction cones and its
   length fits the gripper (``min_width`` < width < ``max_opening - margin``).
2. Grasp frames: y = closing axis, origin at the midpoint, z (approach) sampled at ``approach_angles``
   angles around y; approaches pointing up in the world (from below the table) are dropped.
3. Score = antipodality + approach from above (weighted) + closeness of the grasp to the object's centre.
4. Filter with the gripper's spheres (``gripper.spheres``, [x, y, z, r] in the grasp frame, the hand
   fully open): at the initial object pose no sphere may go below the table (z < r), into the target or
   within the hand's ``padding`` of the object itself; at every planned ``final_poses`` (K x 4 x 4 world
   poses of the object) no sphere may come within its radius of the target.

Ray casting and distances are plain numpy/scipy (no rtree/embree): Möller-Trumbore on all faces, and a
dense surface sample in a KD-tree with the sample's face normal for the inside/outside sign.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from registry import se3
from registry.artifacts import Grasp, GripperSpec, Mesh
from registry.contracts import GraspPlugin
from registry.options import check


# ----------------------------------------------------------------------------------------------- geometry
def _oriented(mesh: Mesh) -> trimesh.Trimesh:
    tm = trimesh.Trimesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), process=True)
    try:
        trimesh.repair.fix_normals(tm)
    except Exception:  # pragma: no cover - graph tools missing: keep the given winding
        pass
    if tm.is_volume and tm.volume < 0:
        tm.invert()
    return tm


def ray_first_hit(tm: trimesh.Trimesh, origins: np.ndarray, dirs: np.ndarray, eps: float = 1e-9,
                  chunk: int = 200_000, farthest_within: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit (t > 0) of each ray on the mesh: (distance, face index); inf / -1 where none.

    With ``farthest_within``, the farthest hit closer than that instead: where a closing jaw that starts
    outside the object first touches it from the other side (across a hollow body, not its wall)."""
    tri = tm.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n_rays, n_f = len(origins), len(tri)
    best_t = np.full(n_rays, np.inf)
    best_f = np.full(n_rays, -1, dtype=np.int64)
    step = max(1, chunk // max(1, n_f))
    for a in range(0, n_rays, step):
        o = origins[a:a + step, None, :]
        d = dirs[a:a + step, None, :]
        p = np.cross(d, e2[None])
        det = np.einsum("rfk,fk->rf", p, e1)
        ok = np.abs(det) > eps
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = o - v0[None]
        u = np.einsum("rfk,rfk->rf", s, p) * inv
        q = np.cross(s, e1[None])
        v = np.einsum("rk,rfk->rf", d[:, 0], q) * inv
        t = np.einsum("fk,rfk->rf", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
        if farthest_within is not None:
            t = np.where(hit & (t < farthest_within), t, -np.inf)
            f = np.argmax(t, axis=1)
            t = np.where(np.isfinite(t), t, np.inf)
        else:
            t = np.where(hit, t, np.inf)
            f = np.argmin(t, axis=1)
        best_t[a:a + step] = t[np.arange(len(f)), f]
        best_f[a:a + step] = np.where(np.isfinite(best_t[a:a + step]), f, -1)
    return best_t, best_f


class SurfaceField:
    """Approximate signed distance to a mesh (negative inside) from a dense surface sample."""

    def __init__(self, tm: trimesh.Trimesh, spacing: float = 0.002, max_points: int = 40_000, seed: int = 0):
        n = int(np.clip(tm.area / spacing**2, 2_000, max_points))
        pts, fidx = trimesh.sample.sample_surface_even(tm, n, seed=seed) if hasattr(
            trimesh.sample, "sample_surface_even") else trimesh.sample.sample_surface(tm, n, seed=seed)
        if len(pts) < n // 2:  # even sampling can return too few points
            pts, fidx = trimesh.sample.sample_surface(tm, n, seed=seed)
        self.points = np.vstack([pts, tm.vertices])
        self.normals = np.vstack([tm.face_normals[fidx], tm.vertex_normals])
        self.tree = cKDTree(self.points)
        self.lo, self.hi = tm.bounds
        self.closed = bool(tm.is_watertight)

    def signed_distance(self, p: np.ndarray) -> np.ndarray:
        d, i = self.tree.query(p)
        if self.closed:
            side = np.einsum("ij,ij->i", p - self.points[i], self.normals[i])
            d = np.where(side < 0, -d, d)
        return d

    def penetrates(self, centres: np.ndarray, radii: np.ndarray, clearance: float = 0.0) -> np.ndarray:
        """Whether each sphere comes within its radius (+ clearance) of the surface or lies inside."""
        out = np.zeros(len(centres), dtype=bool)
        reach = radii + clearance
        near = np.all((centres > self.lo - reach[:, None]) & (centres < self.hi + reach[:, None]), axis=1)
        if near.any():
            out[near] = self.signed_distance(centres[near]) < reach[near]
        return out


def _perp_basis(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N x 3 each) completing the unit vectors y (N x 3) to an orthonormal basis."""
    ref = np.where(np.abs(y[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    a = np.cross(y, ref)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(y, a)
    return a, b


# ----------------------------------------------------------------------------------------------- plugin
class AntipodalGrasp(GraspPlugin):
    """Antipodal point pairs on the mesh, approach directions around the closing axis, sphere filter."""

    version = "1"

    @dataclass(frozen=True)
    class Options:
        n_samples: int = 1000  # surface points (each casts one ray along -normal)
        friction_cone_deg: float = 20.0  # half-angle: both normals within this of the closing axis
        approach_angles: int = 8  # approach directions sampled around the closing axis
        seed: int = 0
        standoff: float = 0.0  # grasp origin moved back along -z (m); negative = deeper
        width_margin: float = 0.01  # width < max_opening - margin
        min_width: float = 0.005
        max_up_deg: float = 0.0  # the approach z may not point above horizontal (never from below the table)
        w_antipodal: float = 1.0  # score weights
        w_top: float = 0.5
        w_centre: float = 0.5
        table_z: float = 0.0
        clearance: float = 0.0  # extra margin added to every sphere radius (m)
        max_grasps: int = 64
        w_com: float = 1.0  # score for a closing axis through the centre of mass (no twist in the hand)
        max_com_offset: float = 0.04  # m; farther and gravity twists the object about the fingers
        approach_path: tuple[float, ...] = (0.05, 0.10)  # m back along the approach: the way in must be clear

        def __post_init__(self):
            check(self.n_samples > 0, "n_samples", f"must be > 0, got {self.n_samples}")
            check(0 < self.friction_cone_deg < 90, "friction_cone_deg",
                  f"must be in (0, 90), got {self.friction_cone_deg}")
            check(self.approach_angles > 0, "approach_angles", f"must be > 0, got {self.approach_angles}")
            for k in ("width_margin", "min_width", "clearance", "max_com_offset"):
                check(getattr(self, k) >= 0, k, f"must be >= 0, got {getattr(self, k)}")
            check(self.max_grasps > 0, "max_grasps", f"must be > 0, got {self.max_grasps}")
            check(all(d >= 0 for d in self.approach_path), "approach_path", "distances must be >= 0")

    def __init__(self, **options):
        super().__init__(**options)
        o = self.opts
        self.n_samples = o.n_samples
        self.cone = np.deg2rad(o.friction_cone_deg)
        self.n_angles = o.approach_angles
        self.seed = o.seed
        self.standoff = o.standoff  # move the grasp origin this far back along -z (deeper = negative)
        self.width_margin = o.width_margin
        self.min_width = o.min_width  # raised to the gripper's own minimum in ``propose``
        self.max_up = np.deg2rad(o.max_up_deg)  # approach z may point at most this much above horizontal
        self.w = (o.w_antipodal, o.w_top, o.w_centre)
        self.table_z = o.table_z
        self.clearance = o.clearance
        self.max_grasps = o.max_grasps
        # the closing axis should pass near the centre of mass, or gravity twists the object in the hand
        self.w_com, self.max_com_offset = o.w_com, o.max_com_offset
        self.approach_path = list(o.approach_path)  # the hand's way in, checked at the start
        self.last_stats: dict[str, int] = {}

    # -- step 1: antipodal pairs in the object frame
    def antipodal_pairs(self, tm: trimesh.Trimesh, max_width: float):
        rng_seed = self.seed
        pts, fidx = trimesh.sample.sample_surface(tm, self.n_samples, seed=rng_seed)
        n1 = tm.face_normals[fidx]
        # both the nearest opposite face (pinching a wall) and the farthest within reach (the whole body)
        t_near, f_near = ray_first_hit(tm, pts - 1e-5 * n1, -n1)
        t_far, f_far = ray_first_hit(tm, pts - 1e-5 * n1, -n1, farthest_within=max_width)
        far = (f_far >= 0) & (t_far > t_near + 1e-4)
        pts, n1 = np.concatenate([pts, pts[far]]), np.concatenate([n1, n1[far]])
        t, f2 = np.concatenate([t_near, t_far[far]]), np.concatenate([f_near, f_far[far]])
        ok = f2 >= 0
        p1, n1, t, f2 = pts[ok], n1[ok], t[ok], f2[ok]
        p2 = p1 - n1 * t[:, None]
        n2 = tm.face_normals[f2]
        axis = -n1  # from p1 to p2
        cos_c = np.cos(self.cone)
        c1 = np.einsum("ij,ij->i", axis, -n1)  # = 1 by construction (ray along -n1)
        c2 = np.einsum("ij,ij->i", axis, n2)  # exit normal should point along the axis
        width = t
        keep = (c1 >= cos_c) & (c2 >= cos_c) & (width > max(self.min_width, 1e-3)) & (width < max_width)
        quality = np.minimum(c1, c2)
        return p1[keep], p2[keep], axis[keep], width[keep], quality[keep]

    # -- the contract
    def propose(self, mesh: Mesh, T_world_obj: np.ndarray, target_mesh: Mesh, T_world_target: np.ndarray,
                final_poses: np.ndarray, gripper: GripperSpec) -> list[Grasp]:
        T_world_obj = np.asarray(T_world_obj, float)
        spheres = np.asarray(gripper.spheres, float).reshape(-1, 4)
        max_open = float(gripper.max_opening)
        self.min_width = max(self.min_width, float(gripper.min_width))
        tm = _oriented(mesh)
        stats = {}
        p1, p2, axis, width, quality = self.antipodal_pairs(tm, max_open - self.width_margin)
        stats["pairs"] = len(width)
        if len(width) == 0:
            self.last_stats = stats
            return []

        # -- step 2: frames (object frame); y = closing axis, both signs (the hand is symmetric)
        mid = 0.5 * (p1 + p2)
        y = axis
        a, b = _perp_basis(y)
        ang = np.arange(self.n_angles) * (2 * np.pi / self.n_angles)
        Y = np.concatenate([np.repeat(y, len(ang), 0), np.repeat(-y, len(ang), 0)])
        Z = np.concatenate([(np.cos(ang)[None, :, None] * a[:, None] + np.sin(ang)[None, :, None] * b[:, None])
                            .reshape(-1, 3)] * 2)
        X = np.cross(Y, Z)
        P = np.concatenate([np.repeat(mid, len(ang), 0)] * 2) - self.standoff * Z
        W = np.concatenate([np.repeat(width, len(ang), 0)] * 2)
        Qa = np.concatenate([np.repeat(quality, len(ang), 0)] * 2)
        T_obj_ee = np.tile(np.eye(4), (len(P), 1, 1))
        T_obj_ee[:, :3, 0], T_obj_ee[:, :3, 1], T_obj_ee[:, :3, 2], T_obj_ee[:, :3, 3] = X, Y, Z, P
        stats["frames"] = len(P)

        # approach in the world: never from below (z pointing up)
        R_wo = T_world_obj[:3, :3]
        z_world = Z @ R_wo.T
        keep = z_world[:, 2] <= np.sin(self.max_up) + 1e-9
        stats["not_from_below"] = int(keep.sum())

        # -- step 3: score
        centre = tm.center_mass if tm.is_volume else tm.bounds.mean(0)
        extent = float(np.linalg.norm(tm.extents)) / 2 + 1e-9
        d_centre = np.linalg.norm(P - centre, axis=1) / extent
        w_a, w_t, w_c = self.w
        rel = centre - P
        d_com = np.linalg.norm(rel - np.einsum("ij,ij->i", rel, Y)[:, None] * Y, axis=1)
        keep &= d_com <= self.max_com_offset
        stats["near_com"] = int(keep.sum())
        score = (w_a * Qa + w_t * np.clip(-z_world[:, 2], 0.0, 1.0) + w_c * (1.0 - np.clip(d_centre, 0.0, 1.0))
                 + self.w_com * (1.0 - np.clip(d_com / extent, 0.0, 1.0)))

        # -- step 4: sphere filter
        idx = np.nonzero(keep)[0]
        if len(spheres) and len(idx):
            c_g, r = spheres[:, :3], spheres[:, 3]
            T_world_ee = T_world_obj[None] @ T_obj_ee[idx]
            cw = np.einsum("nij,sj->nsi", T_world_ee[:, :3, :3], c_g) + T_world_ee[:, None, :3, 3]
            rr = np.broadcast_to(r, cw.shape[:2])
            ok = np.all(cw[..., 2] - self.table_z >= rr, axis=1)  # the table at the start
            stats["table"] = int(ok.sum())
            # the object itself (hand fully open around it), with the hand's padding for the tracked pose's error
            obj_field = SurfaceField(tm, seed=self.seed)
            c_obj = (cw - T_world_obj[:3, 3]) @ R_wo  # world -> object frame
            hit = obj_field.penetrates(c_obj.reshape(-1, 3), rr.reshape(-1), self.clearance + gripper.padding)
            ok &= ~hit.reshape(len(idx), -1).any(1)
            stats["object"] = int(ok.sum())
            if target_mesh is not None:
                tgt = _oriented(target_mesh)
                field = SurfaceField(tgt, seed=self.seed)
                T_tw = se3.inv(np.asarray(T_world_target, float))
                poses = [T_world_obj] + [np.asarray(T, float) for T in np.asarray(final_poses).reshape(-1, 4, 4)]
                # at the start, the spheres also sweep the way in (backed off along the approach)
                path = np.concatenate([c_g] + [c_g - [0.0, 0.0, d] for d in self.approach_path])
                for k, T_wo in enumerate(poses):
                    sel = np.nonzero(ok)[0]
                    if not len(sel):
                        break
                    T_we = T_wo[None] @ T_obj_ee[idx[sel]]
                    cs = path if k == 0 else c_g
                    c = np.einsum("nij,sj->nsi", T_we[:, :3, :3], cs) + T_we[:, None, :3, 3]
                    if k == 0:
                        ok[sel[(c[..., 2] - self.table_z < np.tile(r, len(cs) // len(c_g))).any(1)]] = False
                    c_t = c @ T_tw[:3, :3].T + T_tw[:3, 3]
                    hit = field.penetrates(c_t.reshape(-1, 3), np.tile(r, len(sel) * (len(cs) // len(c_g))),
                                           self.clearance)
                    ok[sel[hit.reshape(len(sel), -1).any(1)]] = False
                stats["target"] = int(ok.sum())
            idx = idx[ok]
        self.last_stats = stats
        order = idx[np.argsort(-score[idx], kind="stable")][: self.max_grasps]
        return [Grasp(T_obj_ee=T_obj_ee[i].copy(), width=float(W[i]), score=float(score[i])) for i in order]
