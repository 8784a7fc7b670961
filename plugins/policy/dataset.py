"""Training samples for keyframe policies, from ``Demo`` objects (plain functions, no torch).

One sample per demo and keyframe ``k`` (K keyframes, poses ``P_0 .. P_{K-1}`` in the target's
first-frame pose, ``n`` = ``n_obs_steps``, ``H`` = ``horizon``)::

    keyframe   k-n+1 ...  k   | k+1  k+2 ... k+H
    obs        |<-- n poses -->|
    actions                   |<---- H poses ---->|    (past the end: P_{K-1} repeated)
    progress                  p_k

Poses are 7-vectors ``[x, y, z, qx, qy, qz, qw]``. Observations follow ``registry.se3.to_pose7``
(qw >= 0, exactly what a runner computes at run time); every other quaternion of a sample (older
observations and all actions) is flipped into the hemisphere of the current observation's, so the
regression target is a continuous function of the observation even across the qw = 0 seam.

Training draws batches from the samples (``batches``: every sample once per pass, in fresh random
order) with SPOT's pose noise on the observations (``augment_obs``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np
from scipy.spatial.transform import Rotation

from registry.artifacts import Demo
from registry.se3 import to_pose7


@dataclass
class PolicySamples:
    obs: np.ndarray  # N x n_obs_steps x 7
    actions: np.ndarray  # N x horizon x 7
    progress: np.ndarray  # N, in [0, 1]
    demo_index: np.ndarray  # N, which demo each sample came from

    def __len__(self) -> int:
        return len(self.progress)


def keyframe_indices(T: np.ndarray, trans: float = 0.05, rot_deg: float = 20.0) -> np.ndarray:
    """SPOT's rule, as a fallback for demos without keyframes: a new keyframe once the pose moved at
    least ``trans`` metres or turned at least ``rot_deg`` since the last one; the final frame too."""
    T = np.asarray(T)
    keep = [0]
    for i in range(1, len(T)):
        last = T[keep[-1]]
        dt = np.linalg.norm(T[i, :3, 3] - last[:3, 3])
        da = Rotation.from_matrix(last[:3, :3].T @ T[i, :3, :3]).magnitude()
        if dt >= trans or np.degrees(da) >= rot_deg:
            keep.append(i)
    if keep[-1] != len(T) - 1:
        keep.append(len(T) - 1)
    return np.asarray(keep, dtype=np.int64)


def demo_keyframes(demo: Demo) -> tuple[np.ndarray, np.ndarray]:
    """The demo's keyframe poses (K x 4 x 4) and their progress (K), filling in what is missing."""
    kf = demo.keyframes if demo.keyframes is not None else keyframe_indices(demo.T_target_grasp)
    kf = np.asarray(kf, dtype=np.int64)
    if demo.progress is not None:
        progress = np.asarray(demo.progress, dtype=np.float64)
        if len(progress) != len(kf):
            raise ValueError(f"demo has {len(kf)} keyframes but {len(progress)} progress labels")
    else:
        progress = np.linspace(0.0, 1.0, len(kf)) if len(kf) > 1 else np.ones(1)
    return np.asarray(demo.T_target_grasp)[kf], np.clip(progress, 0.0, 1.0)


def align_hemisphere(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Flip quaternions ``q`` (... x 4) to the hemisphere of ``ref`` (broadcastable ... x 4)."""
    sign = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    return q * sign


def window(poses7: np.ndarray, k: int, n_obs_steps: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Obs (n x 7) and actions (H x 7) around keyframe ``k`` of one demo, indices clamped at the ends."""
    K = len(poses7)
    obs = poses7[np.clip(np.arange(k - n_obs_steps + 1, k + 1), 0, K - 1)].copy()
    act = poses7[np.clip(np.arange(k + 1, k + 1 + horizon), 0, K - 1)].copy()
    ref = obs[-1:, 3:]
    obs[:, 3:] = align_hemisphere(obs[:, 3:], ref)
    act[:, 3:] = align_hemisphere(act[:, 3:], ref)
    return obs, act


def build_samples(demos: list[Demo], horizon: int = 4, n_obs_steps: int = 1) -> PolicySamples:
    obs, act, prog, idx = [], [], [], []
    for d, demo in enumerate(demos):
        poses, progress = demo_keyframes(demo)
        p7 = to_pose7(poses)
        for k in range(len(p7)):
            o, a = window(p7, k, n_obs_steps, horizon)
            obs.append(o)
            act.append(a)
            prog.append(progress[k])
            idx.append(d)
    if not obs:
        raise ValueError("no training samples: no demos or no keyframes")
    return PolicySamples(
        obs=np.stack(obs), actions=np.stack(act), progress=np.asarray(prog), demo_index=np.asarray(idx)
    )


# ---------------------------------------------------------------------------------------------------
# training batches
# ---------------------------------------------------------------------------------------------------
def augment_obs(obs: np.ndarray, actions: np.ndarray, rng: np.random.Generator, rot_deg: float,
                trans: float) -> tuple[np.ndarray, np.ndarray]:
    """SPOT's pose noise on the observations: a rotation about a random axis by up to ``rot_deg``
    and a translation of up to ``trans`` per axis, the same for all obs steps of a sample. The current
    obs is put back to qw >= 0 and every other quaternion re-aligned to its hemisphere."""
    obs, actions = obs.copy(), actions.copy()
    B, n, _ = obs.shape
    if rot_deg > 0:
        axis = rng.normal(size=(B, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        angle = np.radians(rot_deg) * rng.uniform(size=(B, 1))
        noise = Rotation.from_rotvec(np.repeat(axis * angle, n, axis=0))
        q = (noise * Rotation.from_quat(obs[..., 3:].reshape(-1, 4))).as_quat()
        obs[..., 3:] = q.reshape(B, n, 4)
    if trans > 0:
        obs[..., :3] += rng.uniform(-trans, trans, size=(B, 1, 3))
    ref = obs[:, -1:, 3:]
    ref = ref * np.where(ref[..., 3:] < 0, -1.0, 1.0)
    obs[..., 3:] = align_hemisphere(obs[..., 3:], ref)
    actions[..., 3:] = align_hemisphere(actions[..., 3:], ref)
    return obs, actions


class IndexBatches:
    """Indices in batches, cycling through fresh permutations (every sample once per pass)."""

    def __init__(self, n: int, batch_size: int, rng: np.random.Generator):
        self.n, self.batch_size, self.rng = n, batch_size, rng
        self.queue = np.empty(0, dtype=np.int64)

    def next(self) -> np.ndarray:
        while len(self.queue) < self.batch_size:
            self.queue = np.concatenate([self.queue, self.rng.permutation(self.n)])
        out, self.queue = self.queue[: self.batch_size], self.queue[self.batch_size:]
        return out


def batches(data: PolicySamples, batch_size: int, rng: np.random.Generator, rot_deg: float = 0.0,
            trans: float = 0.0) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Endless ``(obs, actions, progress)`` training batches, the observations augmented; one ``rng``
    draws both the order and the noise (the order of a batch first, then its noise)."""
    index = IndexBatches(len(data), batch_size, rng)
    while True:
        idx = index.next()
        obs, act = augment_obs(data.obs[idx], data.actions[idx], rng, rot_deg, trans)
        yield obs, act, data.progress[idx]
