"""``python -m flows.train task=place robot=panda``: from a capture and one sentence to a measured policy.

The DAG, one node per step of the seed's Chapter 3::

    capture ─► prompter ─► video (per initial scene) ─► interpolator ─► depth ─► calibrate (eq. 3.1)
       │                                          └──► segmenter (all prompts at once)
       └─ stereo pair ─► segmenter ─► mesh (per object)
    tracker (register on frame 0, then track) ─► demos (relative trajectory, keyframes, progress)
       ─► filter ─► policy ─► evaluate (robot x N held-out episodes) ─► MLflow

Every node is a cached Prefect task (``flows.cache``); the algorithms are plain functions and plugins.
"""
from __future__ import annotations

import flows  # noqa: F401  (points Prefect's state under the working directory before it is imported)

import logging
import sys
import time
from pathlib import Path
from typing import Any

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from prefect import flow
from prefect.task_runners import ThreadPoolTaskRunner

import registry
from flows import STATE_DIR, report, steps
from flows.cache import ArtifactStore, NodeLog, Runner, node_key
from registry.artifacts import Capture, Video

log = logging.getLogger("marionette")

PLUGIN_KINDS = ["capture", "prompter", "video", "interpolator", "depth", "segmenter", "mesh", "tracker",
                "filter", "policy", "grasp", "robot"]
# parts of the task that only the evaluation reads: changing them must not recompute the demos
EVAL_ONLY_TASK_KEYS = ("success", "release")


class Pipeline:
    """Builds each node's key from its plugin, config and input keys, and submits it."""

    def __init__(self, cfg: DictConfig, runner: Runner):
        self.cfg = cfg
        self.runner = runner
        self.task = OmegaConf.to_container(cfg.task, resolve=True)
        self.scene_task = {k: v for k, v in self.task.items() if k not in EVAL_ONLY_TASK_KEYS}

    def options(self, kind: str) -> dict:
        node = OmegaConf.to_container(self.cfg[kind], resolve=True)
        return {k: v for k, v in node.items() if k != "name"}  # every other key is a plugin option

    def plugin(self, kind: str):
        return registry.load(kind, self.cfg[kind].name, **self.options(kind))

    def key(self, node: str, kind: str | None, inputs: list, extra: Any = None) -> str:
        # fixed steps have no plugin: the code of the module that computes them goes in instead
        ident = registry.identity(kind, self.cfg[kind].name) if kind else {"code": registry.code_hash("flows.steps")}
        config = OmegaConf.to_container(self.cfg[kind], resolve=True) if kind else None
        return node_key(node, ident, {"config": config, "extra": extra},
                        [i.key if hasattr(i, "key") else str(i) for i in inputs])


def check_plugins(cfg: DictConfig) -> None:
    """Fail before any work when a plugin name is unknown (one line, exit code 2)."""
    for kind in PLUGIN_KINDS:
        registry.check(kind, cfg[kind].name)
    Pipeline(cfg, None).plugin("robot")  # a robot with a missing description file fails here, not at the end


def run(cfg: DictConfig) -> dict:
    check_plugins(cfg)
    store = ArtifactStore(Path(cfg.state_dir).absolute() / "artifacts")
    nodes = NodeLog()
    t0 = time.perf_counter()
    runner_flow = flow(name=f"marionette-{cfg.task.name}", log_prints=False,
                       task_runner=ThreadPoolTaskRunner(max_workers=int(cfg.workers)))(_dag)
    refs = runner_flow(cfg, store, nodes)
    return {"refs": refs, "nodes": nodes, "seconds": time.perf_counter() - t0}


def _dag(cfg: DictConfig, store: ArtifactStore, nodes: NodeLog) -> dict:
    runner = Runner(store, nodes)
    p = Pipeline(cfg, runner)
    task = p.task
    n = int(cfg.capture.n_scenes)

    # -- capture and prompts ------------------------------------------------------------------------
    cap_key = p.key("capture", "capture", [], p.scene_task)
    capture = runner.run("capture", cap_key, lambda: p.plugin("capture").capture(task))
    prompts = runner.run(
        "prompter", p.key("prompter", "prompter", [capture], task["prompt"]),
        lambda: p.plugin("prompter").expand(task["prompt"], [s.rgb for s in capture.load().scenes]))
    log.info("prompts: grasp=%s target=%s", prompts.load().grasp, prompts.load().target)

    # -- one chain per initial scene: video -> interpolate -> depth -> calibrate, segment -> track ----
    stereo_masks = runner.submit(
        "segmenter", p.key("segmenter", "segmenter", [capture, prompts], "stereo"),
        lambda: segment_video(p, stereo_video(capture.load()), prompts.load().objects),
        label="segmenter-stereo", measure=report.mask_quality)
    meshes = runner.submit(
        "mesh", p.key("mesh", "mesh", [capture, prompts, stereo_masks]),
        lambda: {name: p.plugin("mesh").reconstruct(capture.load(), runner.store.get(stereo_masks.node, stereo_masks.key), name)
                 for name in prompts.load().objects},
        after=[stereo_masks])
    factor = int(cfg.interpolation_factor)
    tracks = []
    for i in range(n):
        video = runner.submit(
            "video", p.key("video", "video", [capture, prompts], {"scene": i, "task": p.scene_task}),
            _bind(lambda i: p.plugin("video").generate(capture.load(), i, prompts.load(), task, seed=i), i),
            label=f"video-{i}")
        fast = runner.submit(
            "interpolator", p.key("interpolator", "interpolator", [video], factor),
            _bind(lambda v: p.plugin("interpolator").interpolate(_get(runner, v), factor), video),
            after=[video], label=f"interpolator-{i}")
        rel = runner.submit(
            "depth", p.key("depth", "depth", [fast]),
            _bind(lambda v: p.plugin("depth").estimate(_get(runner, v)), fast),
            after=[fast], label=f"depth-{i}")
        metric = runner.submit(
            "calibrate", p.key("calibrate", None, [rel, capture], OmegaConf.to_container(cfg.calibrate)),
            _bind(lambda r, i: steps.calibrate(_get(runner, r), capture.load().scenes[i].depth,
                                               **cfg.calibrate)[0], rel, i),
            after=[rel], label=f"calibrate-{i}", measure=report.depth_quality)
        masks = runner.submit(
            "segmenter", p.key("segmenter", "segmenter", [fast, prompts]),
            _bind(lambda v: segment_video(p, _get(runner, v), prompts.load().objects), fast),
            after=[fast], label=f"segmenter-{i}", measure=report.mask_quality)
        track = runner.submit(
            "tracker", p.key("tracker", "tracker", [fast, metric, masks, meshes]),
            _bind(lambda v, d, m: track_video(p, _get(runner, v), _get(runner, d), _get(runner, m),
                                              _get(runner, meshes), capture.load().camera), fast, metric, masks),
            after=[fast, metric, masks, meshes], label=f"tracker-{i}", measure=report.track_quality)
        tracks.append(track)
    tracks = [runner.result(t) for t in tracks]
    meshes = runner.result(meshes)
    runner.drain()

    # -- demonstrations, filter, policy, evaluation --------------------------------------------------
    key_cfg = OmegaConf.to_container(cfg.keyframes)
    demos = runner.run(
        "demos", p.key("demos", None, tracks + [prompts], key_cfg),
        lambda: [steps.make_demo(i, t.load(), prompts.load().grasp, prompts.load().target, key_cfg,
                                 truth=t.load().truth)
                 for i, t in enumerate(tracks)])
    verdict = runner.run(
        "filter", p.key("filter", "filter", [demos] + tracks, p.scene_task),
        lambda: p.plugin("filter").judge(demos.load(), [t.load() for t in tracks], task))
    policy_key = p.key("policy", "policy", [demos, verdict])
    ckpt_path = str(store.file("policy", policy_key, ".pt"))
    policy = runner.run(
        "policy", policy_key,
        lambda: {"checkpoint": ckpt_path,
                 **p.plugin("policy").train(kept(demos.load(), verdict.load()), ckpt_path)})
    eval_cfg = OmegaConf.to_container(cfg.eval, resolve=True)
    result = runner.run(
        "evaluate", p.key("evaluate", "robot", [policy, meshes, prompts],
                          {"grasp": OmegaConf.to_container(cfg.grasp), "grasp_id": registry.identity("grasp", cfg.grasp.name),
                           "eval": eval_cfg, "task": task, "loop": registry.code_hash("plugins.sim.rollout")}),
        lambda: evaluate(p, policy.load()["checkpoint"], meshes.load(), prompts.load(), eval_cfg))
    return {"capture": capture, "prompts": prompts, "tracks": tracks, "meshes": meshes, "demos": demos,
            "filter": verdict, "policy": policy, "evaluate": result}


def segment_video(p: Pipeline, video: Video, labels: list[str]):
    masks = p.plugin("segmenter").segment(video, labels)
    if video.truth is not None:  # quality against the hidden truth, on every 20th frame (metrics only)
        from plugins.segmenter.sim import truth_masks

        step = 20
        sub = Video(frames=video.frames[::step], fps=video.fps / step, scene=video.scene, truth=video.truth)
        masks.truth = {"frames": np.arange(0, len(video.frames), step), "index": truth_masks(sub, labels).index}
    return masks


def track_video(p: Pipeline, video: Video, depth, masks, meshes: dict, camera):
    track = p.plugin("tracker").track(video, depth, masks, meshes, camera)
    track.truth = video.truth  # for the sim filter and the metrics only
    return track


def _bind(fn, *args):
    return lambda: fn(*args)


def _get(runner: Runner, pending) -> Any:
    return runner.store.get(pending.node, pending.key)


def kept(demos: list, verdict) -> list:
    out = [d for d, k in zip(demos, verdict.keep) if k]
    if len(out) < 2:
        raise steps.StepError(f"filter: only {len(out)} of {len(demos)} demonstrations survived "
                              f"({'; '.join(r for r in verdict.reasons if r)}); nothing to train on")
    return out


def stereo_video(capture: Capture) -> Video:
    """The stereo pair's left image as a one-frame video (what the segmenter takes)."""
    return Video(frames=capture.stereo.left[None], fps=1.0, scene=capture.stereo_scene, truth=capture.truth)


def evaluate(p: Pipeline, checkpoint: str, meshes: dict, prompts, eval_cfg: dict):
    from plugins.sim.rollout import evaluate as rollout

    runner = p.plugin("policy").load(checkpoint)
    return rollout(p.task, p.plugin("robot"), runner, p.plugin("grasp"), meshes, prompts, **eval_cfg)


def quiet_libraries() -> None:
    """Our own lines say what happened; Prefect's run records and HTTP chatter stay out of the console."""
    for name in ("prefect", "httpx", "httpcore", "alembic", "mlflow", "urllib3", "trimesh", "OpenGL"):
        logging.getLogger(name).setLevel(logging.CRITICAL if name == "prefect" else logging.WARNING)
    # "only got N/M samples" from even surface sampling: the grasp plugin falls back on its own
    logging.getLogger("trimesh.sample").setLevel(logging.ERROR)


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    quiet_libraries()
    try:
        out = run(cfg)
    except (registry.UnknownPlugin, steps.StepError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    return report.finish(cfg, out, HydraConfig.get())


if __name__ == "__main__":
    from flows.preflight import main_guard

    main_guard()
    main()
