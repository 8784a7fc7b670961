"""Quality of each node's output against the simulator's hidden truth (metrics only: no plugin reads
these). Each takes the node's output and the inputs its call received (by name), and returns named figures
(nothing when the input carries no truth, as a real capture does). They are declared per node under the
entry-point group ``marionette.metrics``."""
from __future__ import annotations

import numpy as np

from plugins.sim.replay import mesh_offset
from registry import se3
from registry.artifacts import DepthCalibration, DepthVideo, FilterVerdict, Masks, PoseTrack, Video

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
    rel = np.abs(est - truth) / np.where(truth > 0, truth, 1.0)
    out = {"depth_absrel": float(rel[valid].mean())}
    # where the scene changed since frame 0 (the moving object, what it uncovers): what the tracker
    # needs, and where a fit to the first frame extrapolates; the static table dominates the whole frame
    moved = valid & (np.abs(truth - truth[:1]) > 0.01)
    if moved.any():
        out["depth_absrel_moving"] = float(rel[moved].mean())
    return out


def calibration_quality(fit: DepthCalibration, inputs: dict) -> dict:
    """``depth_quality`` of the metric depth that the calibrate node's fit gives its video."""
    from flows.steps import calibrated

    depth, capture, scene = inputs.get("depth"), inputs.get("capture"), inputs.get("scene")
    if depth is None or capture is None or scene is None:
        return {}
    return depth_quality(calibrated(fit, depth, capture.scenes[scene].depth), inputs)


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
    if not ious:
        return {}
    out = {"mask_iou": float(np.mean(ious))}
    if video.truth.get("hand"):  # the condition apart: a skin-coloured hand over the strings
        out["mask_iou_hand"] = out["mask_iou"]
    return out


def track_quality(track: PoseTrack, inputs: dict) -> dict:
    """Mean translation (m) and rotation (deg) error of both objects' tracks, and their ADD and ADD-S
    (mean distance of the mesh's points at the tracked pose to the same points, or to the nearest point,
    at the true pose: ADD-S does not count a symmetric object's indistinguishable turns)."""
    truth = track.truth or {}
    if "poses" not in truth or "T_world_cam" not in truth:
        return {}
    from plugins.sim.puppet import morph_effects
    from plugins.sim.replay import camera_track

    times = np.arange(len(next(iter(track.poses.values())))) / track.fps
    src = np.clip(np.round(times * float(truth.get("fps", track.fps))).astype(int), 0, len(truth["times"]) - 1)
    cams = camera_track(truth, [morph_effects(truth.get("failure_info"), int(k)) for k in src])
    T_cam_world = np.stack([se3.inv(T) for T in cams])
    meshes = inputs.get("mesh") or {}
    names = list(track.poses)
    errs = {"track_err_m": [], "track_err_deg": [], "track_add_m": [], "track_adds_m": []}
    for index, role in enumerate(("grasp", "target")):
        if role not in truth["poses"] or index >= len(names):
            continue
        gt = T_cam_world @ se3.resample(np.asarray(truth["poses"][role]), np.asarray(truth["times"]), times)
        mesh = meshes.get(names[index])
        offset = mesh_offset(mesh) if mesh is not None else None
        if offset is not None:  # the track is of the mesh's frame: compare with the true pose of that frame
            gt = gt @ offset
        est = track.poses[names[index]]
        errs["track_err_m"].append(np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1).mean())
        errs["track_err_deg"].append(np.mean([np.degrees(se3.distance(a, b)[1]) for a, b in zip(est[::8], gt[::8])]))
        if mesh is not None:
            add, adds = add_adds(mesh.vertices, est[::4], gt[::4])
            errs["track_add_m"].append(add)
            errs["track_adds_m"].append(adds)
    return {k: float(np.mean(v)) for k, v in errs.items() if v}


def add_adds(points: np.ndarray, est: np.ndarray, gt: np.ndarray, n: int = 500) -> tuple[float, float]:
    """Mean ADD and ADD-S over poses, on up to ``n`` of the mesh's vertices."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=float)
    pts = pts[np.random.default_rng(0).choice(len(pts), size=min(n, len(pts)), replace=False)]
    add, adds = [], []
    for a, b in zip(est, gt):
        pa, pb = se3.apply(a, pts), se3.apply(b, pts)
        add.append(np.linalg.norm(pa - pb, axis=1).mean())
        adds.append(cKDTree(pb).query(pa)[0].mean())
    return float(np.mean(add)), float(np.mean(adds))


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
    kinds = [(d.truth or {}).get("failure", "") for d in demos]
    for kind in sorted(set(kinds) - {""}):  # which failure kinds get through
        hit = [r for k, r in zip(kinds, rejected) if k == kind]
        out[f"filter_recall_{kind}"] = sum(hit) / len(hit)
    return out


def interpolation_quality(video: Video, inputs: dict) -> dict:
    """PSNR (dB) of the in-between frames against the sim's own render at those times (every 4th): over
    the whole frame, and over the pixels that change between the two neighbours (where a cross-fade shows
    the moving object twice and a warp must put it once, in the right place)."""
    from plugins.sim.replay import frame_states, replay_world

    factor = int(inputs.get("factor") or 1)
    if factor < 2 or not video.truth or "poses" not in video.truth:
        return {}
    world = replay_world(video)
    _, g, tg, effects = frame_states(video)
    between = [i for i in range(len(video.frames)) if i % factor][::4]
    whole, moving = [], []
    for i in between:
        world.set_pose("target", tg[i])
        world.set_pose("grasp", g[i])
        ref = world.render_rgb(effects=effects[i]).astype(np.float64)
        err = (video.frames[i].astype(np.float64) - ref) ** 2
        whole.append(_psnr(err.mean()))
        a, b = video.frames[i - i % factor], video.frames[min(i - i % factor + factor, len(video.frames) - 1)]
        changed = (np.abs(a.astype(int) - b.astype(int)).max(-1) > 12)
        if changed.sum() > 50:
            moving.append(_psnr(err[changed].mean()))
    out = {"interp_psnr_db": float(np.mean(whole))} if whole else {}
    if moving:
        out["interp_psnr_moving_db"] = float(np.mean(moving))
    return out


def _psnr(mse: float) -> float:
    return float(10 * np.log10(255.0 ** 2 / max(mse, 1e-6)))


def mesh_quality(meshes: dict, inputs: dict) -> dict:
    """Per object, against the library mesh in the true object frame: the symmetric Chamfer distance (m,
    mean of both directions, 3000 surface samples each), the relative volume error and the mean relative
    error of the three extents; the mean over the objects, and whether every mesh is watertight."""
    from scipy.spatial import cKDTree

    from plugins.sim import objects
    from plugins.sim.task import load_task

    rows = []
    for mesh in meshes.values():
        offset = mesh_offset(mesh)
        if offset is None:
            continue
        task = load_task(mesh.truth["task"], require_success=False)
        role = "grasp" if task["grasp"]["name"] == mesh.name else "target"
        true = objects.mesh(task[role])
        est = mesh.to_trimesh()
        est.apply_transform(offset)
        a, b = est.sample(3000, seed=0), true.sample(3000, seed=0)
        chamfer = 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())
        rows.append((chamfer, abs(abs(est.volume) - true.volume) / true.volume,
                     float(np.mean(np.abs(est.extents - true.extents) / true.extents)), est.is_watertight))
    if not rows:
        return {}
    r = np.array(rows, dtype=float)
    return {"mesh_chamfer_m": float(r[:, 0].mean()), "mesh_volume_err": float(r[:, 1].mean()),
            "mesh_extent_err": float(r[:, 2].mean()), "mesh_watertight": float(r[:, 3].min())}


def rollout_quality(result, inputs: dict) -> dict:
    """The rollout's perception: mean position error (m) of the observed grasped object and target
    against the truth, over the episodes that observed through the camera; the share lost."""
    errs = [e.final_error["track_err_m"] for e in result.episodes if "track_err_m" in e.final_error]
    out = {"rollout_track_err_m": float(np.mean(errs))} if errs else {}
    if result.episodes:
        out["rollout_track_lost"] = float(np.mean([e.cause == "track_lost" for e in result.episodes]))
    return out
