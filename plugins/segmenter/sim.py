"""segmenter=sim: oracle masks re-rendered from a sim video's hidden truth.

``truth_masks(video, labels)`` does the work; ``SimSegmenter.segment(video, prompts)`` calls it and
refuses with a clear error for a video without the sim's truth (a real camera's, or a bare image).
A capture image segments as a one-frame video carrying ``capture.truth`` (``scene`` = its index).
"""
from __future__ import annotations

import numpy as np

from plugins.sim.replay import frame_states, replay_world, require_truth
from registry.artifacts import Masks, Video
from registry.contracts import SegmenterPlugin
from registry.options import NoOptions
from registry.options import InputError


def truth_masks(video: Video, labels: list[str]) -> Masks:
    """Visible-pixel masks of ``labels`` (task object names, or "grasp" / "target") at every frame."""
    tr = require_truth(video, "segmenter=sim")
    world = replay_world(video)
    roles = [world.role(lbl) for lbl in labels]
    _, g, tg, effects = frame_states(video)
    T, H, W = video.frames.shape[:3]
    index = np.zeros((T, H, W), dtype=np.uint8)
    scores = np.zeros((T, len(labels)), dtype=np.float32)
    for k in range(T):
        world.set_pose("target", tg[k])
        world.set_pose("grasp", g[k])
        seg = world.segmentation(effects=effects[k])
        for i, r in enumerate(roles):
            index[k][seg[r]] = i + 1
            scores[k, i] = 1.0 if seg[r].any() else 0.0
    del tr
    return Masks(labels=list(labels), index=index, scores=scores)


class SimSegmenter(SegmenterPlugin):
    version = "1"

    Options = NoOptions

    def segment(self, video: Video, prompts: list[str]) -> Masks:
        if not isinstance(video, Video) or not video.truth or "task" not in video.truth:
            raise InputError("segmenter=sim is an oracle: it re-renders the sim video's hidden truth "
                               "(video.truth from video=sim), which this input does not carry; use a real "
                               "segmenter (e.g. segmenter=color) for it")
        return truth_masks(video, prompts)
