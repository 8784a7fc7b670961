"""How the bulky arrays of the artifacts are pickled: depth videos packed (``PackedDepth``, lossy within a
stated step), the rollout video as H.264 (``H264``, for people to watch). ``registry.artifacts`` calls
them from its ``__getstate__``/``__setstate__``; nothing else needs to know."""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

DEPTH_STEP = 2e-3  # a third of the depth stand-in's per-pixel noise (0.3%): the quantisation adds ~1% to it
TRUTH_STEP = 1e-4  # the hidden truth is noise-free and compresses well at a finer step


@dataclass
class PackedDepth:
    """A depth video (0 = invalid) as integers ``q = round(log(depth) / step) - q0`` (1 and up; 0 invalid),
    each row's differences zig-zag coded as uint16 and split into a low and a high byte plane, deflated:
    zlib then sees the noise in one plane and almost nothing in the other, where float16 bytes
    interleave both (float16 at 1.0 has a 0.1% step as well, but compressed to 1.9x this). Level 4, not
    the store's 1: 9% smaller for 0.5 s more a video."""

    step: float
    q0: int
    shape: tuple[int, int, int]
    data: bytes  # zlib of the planes, 2 x T x H x W uint8

    @classmethod
    def pack(cls, depth: Any, step: float) -> Any:
        """Packed, or ``depth`` as it is when it is not a float array the code covers (non-finite
        values, or a range wider than 2^15 steps)."""
        d = np.asarray(depth) if isinstance(depth, np.ndarray) else None
        if d is None or d.ndim != 3 or d.dtype != np.float32 or not d.size or not np.isfinite(d).all():
            return depth
        positive = np.where(d > 0, d, np.inf).min()
        if not np.isfinite(positive):
            return depth
        q0 = int(np.rint(np.log(float(positive)) / step)) - 1
        if np.rint(np.log(float(d.max())) / step) - q0 >= 2 ** 15:
            return depth
        planes = np.empty((2, *d.shape), np.uint8)
        for k, frame in enumerate(d):
            valid = frame > 0
            logs = np.log(frame, where=valid, out=np.zeros(frame.shape, np.float64), dtype=np.float64)
            q = np.where(valid, np.rint(logs / step) - q0, 0).astype(np.int32)
            r = np.diff(q, axis=1, prepend=0)
            z = ((r << 1) ^ (r >> 31)).astype(np.uint16)  # zig-zag: small differences, small numbers
            planes[0, k], planes[1, k] = z & 0xFF, z >> 8
        return cls(step=float(step), q0=q0, shape=tuple(d.shape), data=zlib.compress(planes.tobytes(), 4))

    @staticmethod
    def unpack(packed: Any) -> Any:
        if not isinstance(packed, PackedDepth):
            return packed
        planes = np.frombuffer(zlib.decompress(packed.data), np.uint8).reshape(2, *packed.shape)
        out = np.empty(packed.shape, np.float32)
        for k in range(len(out)):
            z = planes[0, k].astype(np.int32) | (planes[1, k].astype(np.int32) << 8)
            q = np.cumsum((z >> 1) ^ -(z & 1), axis=1)
            out[k] = np.where(q > 0, np.exp((q + packed.q0) * packed.step), 0.0)
        return out


@dataclass
class H264:
    """A video's frames as an mp4 file's bytes (imageio's ffmpeg, quality 7 of 10): a 596-frame rollout
    at 320 x 240 is 0.47 MB against 8.6 MB of deflated frames, its pixels 0.9 levels off on average."""

    mp4: bytes

    @classmethod
    def encode(cls, frames: np.ndarray, fps: float = 25.0) -> "H264":
        import tempfile

        import imageio.v2 as imageio

        with tempfile.TemporaryDirectory() as tmp:
            path = f"{tmp}/video.mp4"
            imageio.mimwrite(path, list(frames), fps=fps, quality=7, macro_block_size=16)
            with open(path, "rb") as f:
                return cls(f.read())

    def decode(self) -> np.ndarray:
        import tempfile

        import imageio.v2 as imageio

        with tempfile.TemporaryDirectory() as tmp:
            path = f"{tmp}/video.mp4"
            with open(path, "wb") as f:
                f.write(self.mp4)
            return np.stack(imageio.mimread(path, memtest=False))
