"""The rollout video: steps the world and keeps every ``every``-th frame, with the predicted progress
and the phase drawn on it."""
from __future__ import annotations

import cv2
import numpy as np

VIDEO_EVERY = 20  # physics steps per recorded frame (25 fps at 2 ms)


class Recorder:
    def __init__(self, world, record: bool, scale: float = 0.5, every: int = VIDEO_EVERY):
        self.world, self.record, self.scale, self.every = world, record, scale, every
        self.frames: list[np.ndarray] = []
        self.progress = 0.0
        self.phase = ""
        self._n = 0

    @property
    def fps(self) -> float:
        """The video's frame rate: one frame every ``every`` physics steps."""
        return 1.0 / (self.every * float(self.world.model.opt.timestep))

    def step(self) -> None:
        self.world.step()
        self._n += 1
        if self.record and self._n % self.every == 0:
            self.frames.append(self._frame())

    def _frame(self) -> np.ndarray:
        img = self.world.render_rgb()
        img = cv2.resize(img, None, fx=self.scale, fy=self.scale, interpolation=cv2.INTER_AREA)
        w = img.shape[1]
        cv2.rectangle(img, (8, 8), (8 + int((w // 3) * self.progress), 20), (60, 200, 60), -1)
        cv2.rectangle(img, (8, 8), (8 + w // 3, 20), (220, 220, 220), 1)
        cv2.putText(img, f"{self.phase} {self.progress:.0%}", (12, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (230, 230, 230), 1, cv2.LINE_AA)
        return img
