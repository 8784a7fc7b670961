"""Quality of each node's output against the simulator's hidden truth (metrics only: no plugin reads
these). Each takes the node's output and the inputs its call received (by name), and returns named figures
(nothing when the input carries no truth, as a real capture does). They are declared per node under the
entry-point group ``marionette.metrics``."""
from __future__ import annotations

import numpy as np

from registry import se3
from registry.artifacts import DepthVideo, FilterVerdict, Masks, PoseTrack, Video

MASK_TRUTH_EVERY = 20  # frames between the masks rendered from the truth (rendering every frame is slow)


def depth_quality(depth: DepthVideo, inputs: dict) -> dict:
    """AbsRel of the calibrated depth on the frames whose true depth the record keeps."""
    truth = (depth.truth or {}).get("depth")
    if truth is None:
        return {}
    est = depth.depth[depth.truth.get("depth_frames", slice(None))]
    valid = (truth > 0) & (est > 0)
    if not valid.any():
        return {}
    return {"depth_absrel": float((np.abs(est[valid] - truth[valid]) / truth[valid]).mean())}


def mask_quality(masks: Masks, inputs: dict) -> dict:
    """Mean IoU of each object's mask against its true visible pixels, on every 20th frame (of the video
    segmented, or of the capture's stereo image)."""
    from plugins.segmenter.sim import truth_masks

    video = inputs.get("interpolator")
    if video is None and inputs.get("capture") is not None:
        video = inputs["capture"].stereo_video()
    if video is None or not video.truth or "task" not in video.truth:
        return {}
    frames = np.arange(0, len(video.frames), MASK_TRUTH_EVERY)
    sub = Video(frames=video.frames[frames], fps=video.fps / MASK_TRUTH_EVERY, scene=video.scene,
                truth=video.truth)
    truth = truth_masks(sub, masks.labels).index
    est = masks.index[frames]
    ious = []
    for i in range(len(masks.labels)):
        a, b = est == i + 1, truth == i + 1
        union = (a | b).sum(axis=(1, 2))
        inter = (a & b).sum(axis=(1, 2))
        ok = union > 0
        if ok.any():
            ious.append(float((inter[ok] / union[ok]).mean()))
    return {"mask_iou": float(np.mean(ious))} if ious else {}


def track_quality(track: PoseTrack, inputs: dict) -> dict:
    """Mean translation (m) and rotation (deg) error of both objects' tracks."""
    truth = track.truth or {}
    if "poses" not in truth or "T_world_cam" not in truth:
        return {}
    times = np.arange(len(next(iter(track.poses.values())))) / track.fps
    T_cam_world = se3.inv(np.asarray(truth["T_world_cam"]))
    names = list(track.poses)
    errs_t, errs_r = [], []
    for index, role in enumerate(("grasp", "target")):
        if role not in truth["poses"] or index >= len(names):
            continue
        gt = T_cam_world[None] @ se3.resample(np.asarray(truth["poses"][role]), np.asarray(truth["times"]), times)
        est = track.poses[names[index]]
        errs_t.append(np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1).mean())
        errs_r.append(np.mean([np.degrees(se3.distance(a, b)[1]) for a, b in zip(est[::8], gt[::8])]))
    if not errs_t:
        return {}
    return {"track_err_m": float(np.mean(errs_t)), "track_err_deg": float(np.mean(errs_r))}


def filter_quality(verdict: FilterVerdict, inputs: dict) -> dict:
    """Precision and recall of the rejections against the videos' hidden failure labels."""
    demos = inputs.get("demos")
    if not demos or not any(d.truth for d in demos):
        return {}
    failed = [bool((d.truth or {}).get("failure")) for d in demos]
    rejected = [not k for k in verdict.keep]
    tp = sum(f and r for f, r in zip(failed, rejected))
    out = {"videos_failed": float(sum(failed))}
    if any(rejected):
        out["filter_precision"] = tp / sum(rejected)
    if any(failed):
        out["filter_recall"] = tp / sum(failed)
    return out
