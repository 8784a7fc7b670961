"""SE(3) helpers on 4 x 4 matrices, built on scipy's Rotation (quaternions in scipy order x, y, z, w)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def make(R: np.ndarray | Rotation | None = None, t=None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R.as_matrix() if isinstance(R, Rotation) else np.asarray(R)
    if t is not None:
        T[:3, 3] = t
    return T


def inv(T: np.ndarray) -> np.ndarray:
    """Inverse of one pose or a stack of poses (... x 4 x 4)."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def to_pose7(T: np.ndarray) -> np.ndarray:
    """(... x 4 x 4) -> (... x 7) as [x, y, z, qx, qy, qz, qw], with qw >= 0."""
    T = np.asarray(T)
    flat = T.reshape(-1, 4, 4)
    q = Rotation.from_matrix(flat[:, :3, :3]).as_quat()
    q = q * np.where(q[:, 3:4] < 0, -1.0, 1.0)
    out = np.concatenate([flat[:, :3, 3], q], axis=1)
    return out.reshape(T.shape[:-2] + (7,))


def from_pose7(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    flat = p.reshape(-1, 7)
    T = np.tile(np.eye(4), (len(flat), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(flat[:, 3:]).as_matrix()
    T[:, :3, 3] = flat[:, :3]
    return T.reshape(p.shape[:-1] + (4, 4))


def distance(Ta: np.ndarray, Tb: np.ndarray) -> tuple[float, float]:
    """Translation distance (m) and rotation angle (rad) between two poses."""
    dt = float(np.linalg.norm(Ta[:3, 3] - Tb[:3, 3]))
    dR = Rotation.from_matrix(Ta[:3, :3].T @ Tb[:3, :3])
    return dt, float(dR.magnitude())


def interpolate(T0: np.ndarray, T1: np.ndarray, s: float | np.ndarray) -> np.ndarray:
    """Geodesic-per-part interpolation (lerp translation, slerp rotation); s in [0, 1]."""
    s_arr = np.atleast_1d(np.asarray(s, dtype=float))
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))
    out = np.tile(np.eye(4), (len(s_arr), 1, 1))
    out[:, :3, :3] = slerp(s_arr).as_matrix()
    out[:, :3, 3] = (1 - s_arr)[:, None] * T0[:3, 3] + s_arr[:, None] * T1[:3, 3]
    return out if np.ndim(s) else out[0]


def resample(poses: np.ndarray, times: np.ndarray, new_times: np.ndarray) -> np.ndarray:
    """Resample a pose track (T x 4 x 4 at ``times``) at ``new_times`` (clamped to the ends)."""
    new_times = np.clip(new_times, times[0], times[-1])
    slerp = Slerp(times, Rotation.from_matrix(poses[:, :3, :3]))
    out = np.tile(np.eye(4), (len(new_times), 1, 1))
    out[:, :3, :3] = slerp(new_times).as_matrix()
    for k in range(3):
        out[:, k, 3] = np.interp(new_times, times, poses[:, k, 3])
    return out


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` (N x 3, frame b) in frame a, for ``T = T_a_b``."""
    return np.asarray(points) @ T[:3, :3].T + T[:3, 3]


def rot(axis: str, angle: float) -> np.ndarray:
    return make(Rotation.from_euler(axis, angle))


def trans(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    return make(t=[x, y, z])


def mj_to_T(pos: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo (pos, quat w-x-y-z) to a 4 x 4 pose."""
    q = np.asarray(quat_wxyz, dtype=float)
    return make(Rotation.from_quat([q[1], q[2], q[3], q[0]]), pos)


def T_to_mj(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4 x 4 pose to MuJoCo (pos, quat w-x-y-z)."""
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return T[:3, 3].copy(), np.array([w, x, y, z])


def from_spec(spec=None) -> np.ndarray:
    """A pose as config writes it: ``{xyz: [..], rpy: [..]}`` or ``{xyz: [..], yaw: ..}`` (radians;
    rpy is extrinsic x-y-z, as URDF), a 6-list xyz + rpy, or a 4 x 4 matrix. None is the identity."""
    if spec is None:
        return np.eye(4)
    if isinstance(spec, np.ndarray) and spec.shape == (4, 4):
        return spec.astype(float)
    if hasattr(spec, "get"):
        xyz = spec.get("xyz", (0.0, 0.0, 0.0))
        rpy = spec.get("rpy", (0.0, 0.0, float(spec.get("yaw", 0.0))))
    else:
        vals = [float(v) for v in spec]
        xyz, rpy = vals[:3], (vals[3:6] if len(vals) >= 6 else (0.0, 0.0, 0.0))
    return make(Rotation.from_euler("xyz", np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))
