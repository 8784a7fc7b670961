"""What a run tells its user: the per-node table, the MLflow run (params, metrics, artifacts) and the
closing lines. (The quality metrics against the sim's hidden truth are ``plugins/sim/metrics.py``.)"""
from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Callable

import numpy as np
from omegaconf import DictConfig, OmegaConf

from flows import faults
from registry.files import atomic_path


log = logging.getLogger("marionette")

# -- the per-node table -----------------------------------------------------------------------------
def node_table(summary: dict[str, dict], order: list[str]) -> str:
    rows = ["| node | runs | cache hits | wall time (s) |", "|---|---:|---:|---:|"]
    total = 0.0
    for node in sorted(summary, key=lambda n: order.index(n) if n in order else len(order)):
        s = summary[node]
        total += s["seconds"]
        rows.append(f"| {node} | {s['runs']} | {s['hits']}/{s['runs']} | {s['seconds']:.1f} |")
    rows.append(f"| total (compute) | | | {total:.1f} |")
    return "\n".join(rows)


# -- plots ------------------------------------------------------------------------------------------
def quality_table(by_node: dict[str, dict[str, float]], order: list[str]) -> str:
    """Each stage's quality against the sim's truth (means over its runs), in DAG order."""
    rows = ["| stage | metric | value |", "|---|---|---:|"]
    for node in order:
        for k, v in sorted(by_node.get(node, {}).items()):
            rows.append(f"| {node} | {k} | {v:.4g} |")
    return "\n".join(rows)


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


def write_video(frames: np.ndarray, path: Path, fps: float) -> Path:
    import imageio.v2 as imageio

    imageio.mimwrite(path, list(frames), fps=fps, quality=7, macro_block_size=16)
    return path


# -- the end of a run -------------------------------------------------------------------------------
NODE_KEYS = "nodes.json"  # per node, the cache keys a run used (a list for per-scene nodes)


def rendered(ref, suffix: str, out: Path, make: Callable[[Path], Path]) -> Path:
    """``out``, drawn by ``make`` once per cache entry: the drawing is kept beside the entry it shows
    (``<key><suffix>``, removed with it by ``flows.cache gc``), so a rerun copies it instead of drawing
    (the trajectory plot and the rollout video cost ~2.5 s of an identical rerun)."""
    kept = ref.store.path(ref.node.name, ref.key, suffix)
    if kept.exists():
        shutil.copyfile(kept, out)
        return out
    make(out)
    with atomic_path(kept) as tmp:
        shutil.copyfile(out, tmp)
    return out


def node_keys(refs: dict) -> dict[str, list[str]]:
    return {node: [r.key for r in (ref if isinstance(ref, list) else [ref])] for node, ref in refs.items()}


def finish(cfg: DictConfig, out: dict, dag: list) -> float:
    import mlflow
    from hydra.core.hydra_config import HydraConfig

    from flows import tracking
    from flows.dag import kinds, order

    hydra_cfg = HydraConfig.get()
    refs, nodes = out["refs"], out["nodes"]
    summary = nodes.summary()
    result = refs["evaluate"].load()
    verdict = refs["filter"].load()
    policy = refs["trained"].load()
    outdir = Path(hydra_cfg.runtime.output_dir)
    table = node_table(summary, order(dag))
    (outdir / "nodes.md").write_text(table + "\n")
    quality = quality_table(nodes.metrics_by_node(), [n.name for n in dag])
    (outdir / "quality.md").write_text(quality + "\n")

    exp_id = tracking.setup(cfg.mlflow.tracking_uri, cfg.mlflow.experiment)
    tags = {"task": cfg.task.name, "robot": result.robot, "marionette.commit": tracking.code_commit(),
            "marionette.versions": tracking.library_versions()}
    parent = None
    if str(hydra_cfg.mode) == "RunMode.MULTIRUN":
        parent = tracking.parent_run(exp_id, str(hydra_cfg.sweep.dir), tracking.sweep_run_name(str(hydra_cfg.sweep.dir)))
        tags["mlflow.parentRunId"] = parent
    run_name = f"{cfg.task.name}-{result.robot}-{hydra_cfg.job.num if parent else 'run'}"
    with mlflow.start_run(experiment_id=exp_id, run_name=run_name, tags=tags) as run:
        params = {}
        for kind in kinds(dag):
            params.update(tracking.flatten(OmegaConf.to_container(cfg[kind], resolve=True), f"{kind}."))
        params.update(tracking.flatten(OmegaConf.to_container(cfg.eval, resolve=True), "eval."))
        params.update(tracking.flatten(OmegaConf.to_container(cfg.keyframes, resolve=True), "keyframes."))
        params["task"] = cfg.task.name
        params.update(tracking.flatten(OmegaConf.to_container(cfg.runner, resolve=True), "runner."))
        params["workers"] = cfg.workers
        tracking.log_params(params)
        faults.reached("report", "mlflow")  # the fault harness's last point: the MLflow run half logged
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
        mlflow.log_artifact(str(outdir / "quality.md"))
        if Path(policy["path"]).exists():
            mlflow.log_artifact(policy["path"], "checkpoint")
        mlflow.log_artifact(str(rendered(refs["filter"], ".trajectories.png", outdir / "trajectories.png",
                                         lambda p: plot_trajectories(refs["demos"].load(), verdict.keep, p))))
        if result.video is not None and len(result.video):
            mlflow.log_artifact(str(rendered(refs["evaluate"], ".rollout.mp4", outdir / "rollout.mp4",
                                             lambda p: write_video(result.video, p, result.video_fps))))
        with open(outdir / "episodes.md", "w") as f:
            f.write("| episode | success | cause | steps |\n|---:|---|---|---:|\n")
            for i, e in enumerate(result.episodes):
                f.write(f"| {i} | {e.success} | {e.cause or '-'} | {e.steps} |\n")
        mlflow.log_artifact(str(outdir / "episodes.md"))
        mlflow.log_dict(node_keys(refs), NODE_KEYS)  # what this run used: flows.cache gc keeps these
        run_id = run.info.run_id

    hits = sum(s["hits"] for s in summary.values())
    runs = sum(s["runs"] for s in summary.values())
    print(table)
    if quality.count("\n") > 1:
        print("quality against the simulator's truth:\n" + quality)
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
