"""What a run tells its user: quality metrics against the sim's hidden truth, the per-node table, the
MLflow run (params, metrics, artifacts) and the closing lines."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from registry import se3
from registry.artifacts import DepthVideo, PoseTrack

log = logging.getLogger("marionette")

NODE_ORDER = ["capture", "prompter", "video", "interpolator", "depth", "calibrate", "segmenter", "mesh",
              "tracker", "demos", "filter", "policy", "evaluate"]


# -- quality against the hidden truth (None of this is visible to the plugins) ----------------------
def depth_quality(depth: DepthVideo) -> dict:
    truth = (depth.truth or {}).get("depth")
    if truth is None:
        return {}
    est = depth.depth[depth.truth.get("depth_frames", slice(None))]
    valid = (truth > 0) & (est > 0)
    if not valid.any():
        return {}
    absrel = np.abs(est[valid] - truth[valid]) / truth[valid]
    return {"depth_absrel": float(absrel.mean())}


def mask_quality(masks) -> dict:
    """Mean IoU of each object's mask against the true visible pixels (on the frames the truth has)."""
    truth = getattr(masks, "truth", None)
    if not truth:
        return {}
    est = masks.index[truth["frames"]]
    ious = []
    for i in range(len(masks.labels)):
        a, b = est == i + 1, truth["index"] == i + 1
        union = (a | b).sum(axis=(1, 2))
        inter = (a & b).sum(axis=(1, 2))
        ok = union > 0
        if ok.any():
            ious.append(float((inter[ok] / union[ok]).mean()))
    return {"mask_iou": float(np.mean(ious))} if ious else {}


def track_quality(track: PoseTrack) -> dict:
    truth = track.truth or {}
    if "poses" not in truth or "T_world_cam" not in truth:
        return {}
    times = np.arange(len(next(iter(track.poses.values())))) / track.fps
    T_cam_world = se3.inv(np.asarray(truth["T_world_cam"]))
    errs_t, errs_r = [], []
    for role, name in (("grasp", 0), ("target", 1)):
        names = list(track.poses)
        if role not in truth["poses"] or name >= len(names):
            continue
        gt = T_cam_world[None] @ se3.resample(np.asarray(truth["poses"][role]), np.asarray(truth["times"]), times)
        est = track.poses[names[name]]
        errs_t.append(np.linalg.norm(est[:, :3, 3] - gt[:, :3, 3], axis=1).mean())
        errs_r.append(np.mean([np.degrees(se3.distance(a, b)[1]) for a, b in zip(est[::8], gt[::8])]))
    if not errs_t:
        return {}
    return {"track_err_m": float(np.mean(errs_t)), "track_err_deg": float(np.mean(errs_r))}


def filter_quality(demos: list, keep: list[bool]) -> dict:
    """Precision and recall of the rejections against the videos' hidden failure labels."""
    failed = [bool((d.truth or {}).get("failure")) for d in demos]
    if not any(d.truth for d in demos):
        return {}
    rejected = [not k for k in keep]
    tp = sum(f and r for f, r in zip(failed, rejected))
    out = {"videos_failed": float(sum(failed))}
    if any(rejected):
        out["filter_precision"] = tp / sum(rejected)
    if any(failed):
        out["filter_recall"] = tp / sum(failed)
    return out


# -- the per-node table -----------------------------------------------------------------------------
def node_table(summary: dict[str, dict]) -> str:
    rows = ["| node | runs | cache hits | wall time (s) |", "|---|---:|---:|---:|"]
    total = 0.0
    for node in sorted(summary, key=lambda n: NODE_ORDER.index(n) if n in NODE_ORDER else 99):
        s = summary[node]
        total += s["seconds"]
        rows.append(f"| {node} | {s['runs']} | {s['hits']}/{s['runs']} | {s['seconds']:.1f} |")
    rows.append(f"| total (compute) | | | {total:.1f} |")
    return "\n".join(rows)


# -- plots ------------------------------------------------------------------------------------------
def plot_trajectories(demos: list, keep: list[bool], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(10, 4.5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for d, k in zip(demos, keep):
        p = d.T_target_grasp[:, :3, 3]
        style = dict(color="tab:blue" if k else "tab:red", alpha=0.8 if k else 0.5, lw=1)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], **style)
        kf = p[d.keyframes]
        ax.scatter(kf[:, 0], kf[:, 1], kf[:, 2], s=6, color=style["color"])
        ax2.plot(p[:, 0], p[:, 2], **style)
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_zlabel("z (m)")
    ax.set_title("grasped object in the target frame\nblue: kept, red: rejected")
    ax2.set_xlabel("x (m)"), ax2.set_ylabel("z (m)"), ax2.set_title("side view")
    ax2.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_video(frames: np.ndarray, path: Path, fps: float = 20) -> Path:
    import imageio.v2 as imageio

    imageio.mimwrite(path, list(frames), fps=fps, quality=7, macro_block_size=16)
    return path


# -- the end of a run -------------------------------------------------------------------------------
def finish(cfg: DictConfig, out: dict, hydra_cfg: Any) -> float:
    import mlflow

    from flows import tracking

    refs, nodes = out["refs"], out["nodes"]
    summary = nodes.summary()
    result = refs["evaluate"].load()
    verdict = refs["filter"].load()
    policy = refs["policy"].load()
    demos = refs["demos"].load()
    outdir = Path(hydra_cfg.runtime.output_dir)
    table = node_table(summary)
    (outdir / "nodes.md").write_text(table + "\n")

    exp_id = tracking.setup(cfg.mlflow.tracking_uri, cfg.mlflow.experiment)
    tags = {"task": cfg.task.name, "robot": result.robot}
    parent = None
    if str(hydra_cfg.mode) == "RunMode.MULTIRUN":
        parent = tracking.parent_run(exp_id, str(hydra_cfg.sweep.dir), f"sweep {Path(hydra_cfg.sweep.dir).name}")
        tags["mlflow.parentRunId"] = parent
    run_name = f"{cfg.task.name}-{result.robot}-{hydra_cfg.job.num if parent else 'run'}"
    with mlflow.start_run(experiment_id=exp_id, run_name=run_name, tags=tags) as run:
        params = {}
        for kind in ["capture", "prompter", "video", "interpolator", "depth", "segmenter", "mesh", "tracker",
                     "filter", "policy", "grasp", "robot"]:
            params.update(tracking.flatten(OmegaConf.to_container(cfg[kind], resolve=True), f"{kind}."))
        params.update(tracking.flatten(OmegaConf.to_container(cfg.eval, resolve=True), "eval."))
        params.update(tracking.flatten(OmegaConf.to_container(cfg.keyframes, resolve=True), "keyframes."))
        params["task"] = cfg.task.name
        tracking.log_params(params)
        metrics = {"success_rate": result.success_rate, f"success_rate.{result.robot}": result.success_rate,
                   "demos_kept": sum(verdict.keep), "demos_rejected": len(verdict.keep) - sum(verdict.keep),
                   "wall_seconds": out["seconds"]}
        for node, s in summary.items():
            metrics[f"time.{node}"] = s["seconds"]
            metrics[f"cache_hit.{node}"] = s["hits"] / s["runs"]
        for name in ("train_seconds", "final_loss"):
            if name in policy:
                metrics[f"policy.{name}"] = float(policy[name])
        metrics.update(nodes.metric_means())
        metrics.update(filter_quality(demos, verdict.keep))
        causes: dict[str, int] = {}
        for e in result.episodes:
            if not e.success:
                causes[e.cause] = causes.get(e.cause, 0) + 1
        for cause, count in causes.items():
            metrics[f"failures.{cause}"] = count
        mlflow.log_metrics(metrics)
        for step, loss in policy.get("loss_curve", []):
            mlflow.log_metric("train_loss", float(loss), step=int(step))
        cfg_path = outdir / "config.yaml"
        cfg_path.write_text(OmegaConf.to_yaml(cfg, resolve=True))
        mlflow.log_artifact(str(cfg_path))
        mlflow.log_artifact(str(outdir / "nodes.md"))
        if Path(policy["checkpoint"]).exists():
            mlflow.log_artifact(policy["checkpoint"], "checkpoint")
        mlflow.log_artifact(str(plot_trajectories(demos, verdict.keep, outdir / "trajectories.png")))
        if result.video is not None and len(result.video):
            mlflow.log_artifact(str(write_video(result.video, outdir / "rollout.mp4")))
        with open(outdir / "episodes.md", "w") as f:
            f.write("| episode | success | cause | steps |\n|---:|---|---|---:|\n")
            for i, e in enumerate(result.episodes):
                f.write(f"| {i} | {e.success} | {e.cause or '-'} | {e.steps} |\n")
        mlflow.log_artifact(str(outdir / "episodes.md"))
        run_id = run.info.run_id

    hits = sum(s["hits"] for s in summary.values())
    runs = sum(s["runs"] for s in summary.values())
    print(table)
    print(f"cache: {hits}/{runs} node runs were cache hits"
          + (" (every node)" if hits == runs else ""))
    print(f"demos kept: {sum(verdict.keep)}/{len(verdict.keep)}"
          + "".join(f"\n  rejected scene {i}: {r}" for i, r in enumerate(verdict.reasons) if r))
    if causes:
        print("failures by cause: " + ", ".join(f"{c}={n}" for c, n in sorted(causes.items())))
    n_ok = sum(e.success for e in result.episodes)
    print(f"success rate ({cfg.task.name}, {result.robot}): {result.success_rate:.2f} "
          f"({n_ok}/{len(result.episodes)})")
    print(f"mlflow run id: {run_id}  (outputs: {outdir})")
    return result.success_rate
