"""The pose normaliser of SPOT, fitted on the training data and saved inside the checkpoint.

A pose vector is ``[x, y, z, qx, qy, qz, qw]`` (scipy order, as ``registry.se3.to_pose7`` writes it).
Translation is mapped per axis to [-1, 1] by the data's min/max (an affine map, like Diffusion Policy's
``LinearNormalizer`` in ``limits`` mode); the quaternion part is only unit-normalised, both ways.
"""
from __future__ import annotations

import numpy as np
import torch

RANGE_EPS = 1e-4  # an axis whose data spans less than this is centred, not stretched


class PoseNormalizer:
    def __init__(self, scale: np.ndarray, offset: np.ndarray):
        self.scale = np.asarray(scale, dtype=np.float64).reshape(3)
        self.offset = np.asarray(offset, dtype=np.float64).reshape(3)
        self._cache: dict = {}

    @classmethod
    def fit(cls, poses: np.ndarray) -> "PoseNormalizer":
        """Fit on any ``... x 7`` array of poses (every observation and action of the training set)."""
        t = np.asarray(poses, dtype=np.float64).reshape(-1, 7)[:, :3]
        lo, hi = t.min(axis=0), t.max(axis=0)
        span = hi - lo
        flat = span < RANGE_EPS
        scale = np.where(flat, 1.0, 2.0 / np.where(flat, 1.0, span))
        offset = np.where(flat, -(lo + hi) / 2.0, -1.0 - lo * scale)
        return cls(scale, offset)

    # -- both numpy and torch, same maths ------------------------------------------------------------
    def _params(self, x):
        if isinstance(x, np.ndarray):
            return self.scale, self.offset
        key = (x.device, x.dtype)
        if key not in self._cache:
            self._cache[key] = (
                torch.as_tensor(self.scale, dtype=x.dtype, device=x.device),
                torch.as_tensor(self.offset, dtype=x.dtype, device=x.device),
            )
        return self._cache[key]

    @staticmethod
    def _unit(q):
        if isinstance(q, np.ndarray):
            return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
        return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    @staticmethod
    def _cat(a, b):
        return np.concatenate([a, b], axis=-1) if isinstance(a, np.ndarray) else torch.cat([a, b], dim=-1)

    def normalize(self, pose):
        scale, offset = self._params(pose)
        return self._cat(pose[..., :3] * scale + offset, self._unit(pose[..., 3:]))

    def unnormalize(self, x):
        scale, offset = self._params(x)
        return self._cat((x[..., :3] - offset) / scale, self._unit(x[..., 3:]))

    # -- checkpoint (plain tensors, loadable with torch.load(weights_only=True)) ---------------------
    def state_dict(self) -> dict:
        return {"scale": torch.as_tensor(self.scale), "offset": torch.as_tensor(self.offset)}

    @classmethod
    def from_state_dict(cls, state: dict) -> "PoseNormalizer":
        return cls(np.asarray(state["scale"]), np.asarray(state["offset"]))
