"""``python -m flows.train task=place robot=panda``: from a capture and one sentence to a measured policy.

The DAG below is the seed's Chapter 3, one node per step, declared once: its plugin kind (or none, for
a fixed step), its inputs by name, whether it runs per initial scene, and its call. ``flows.dag`` derives
each node's cache key, its waits and its (lazily loaded) arguments from that declaration, so a node
cannot read an input its key does not contain::

    capture ─► prompter ─► video (per initial scene) ─► interpolator ─► depth ─► calibrate (eq. 3.1's fit)
       │                                          └──► segmenter (all prompts at once)
       └─ stereo pair ─► segmenter ─► mesh (per object)
    tracker (register on frame 0, then track) ─► demos (relative trajectory, keyframes, progress)
       ─► filter ─► policy ─► evaluate (robot x N held-out episodes) ─► MLflow
"""
from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Callable

import hydra
from omegaconf import DictConfig

from flows import steps
from flows.dag import Node, Pipeline, validate
from flows.jobs import Settings
from registry import symmetry
from registry.artifacts import Capture, Demo, FilterVerdict, Mesh, PoseTrack, Prompts, Video

log = logging.getLogger("marionette")

# parts of the task that only the evaluation reads: changing them must not recompute the demos
EVAL_ONLY_TASK_KEYS = ("success", "release", "dwell", "particles")


# -- the calls: each receives its plugin (or its step's config), then its inputs by name ---------------
def capture_scenes(capture, task) -> Capture:
    return capture.capture(task)


def expand_prompt(prompter, capture: Capture, prompt: str) -> Prompts:
    return prompter.expand(prompt, [s.rgb for s in capture.scenes])


def segment_stereo(segmenter, capture: Capture, prompter: Prompts):
    return segmenter.segment(capture.stereo_video(), prompter.objects)


def reconstruct_meshes(mesh, capture: Capture, stereo_masks, prompter: Prompts) -> dict[str, Mesh]:
    meshes = {name: mesh.reconstruct(capture, stereo_masks, name) for name in prompter.objects}
    for m in meshes.values():  # the hidden record passed along, for the sim tracker and the metrics
        m.truth = None if capture.truth is None else {**capture.truth, "stereo_scene": capture.stereo_scene}
    return meshes


def generate_video(video, capture: Capture, prompter: Prompts, task, scene: int) -> Video:
    return video.generate(capture, scene, prompter, task, seed=scene)


def interpolate_video(interpolator, video: Video, factor: int) -> Video:
    return interpolator.interpolate(video, factor)


def estimate_depth(depth, interpolator: Video):
    return depth.estimate(interpolator)


def calibrate_depth(config, depth, capture: Capture, scene: int):
    return steps.fit_calibration(depth, capture.scenes[scene].depth, **config)


def segment_video(segmenter, interpolator: Video, prompter: Prompts):
    return segmenter.segment(interpolator, prompter.objects)


def track_objects(tracker, interpolator: Video, depth, calibrate, segmenter, mesh, capture: Capture,
                  scene: int) -> PoseTrack:
    metric = steps.calibrated(calibrate, depth, capture.scenes[scene].depth)  # the cache keeps the fit only
    track = tracker.track(interpolator, metric, segmenter, mesh, capture.camera)
    track.truth = interpolator.truth  # the hidden record passed along, for the sim filter and the metrics
    return track


def make_demos(config, tracker: list[PoseTrack], prompter: Prompts, mesh: dict[str, Mesh]) -> list[Demo]:
    """One demo per video; a symmetric grasped object's arbitrary turn about its axis is taken out of its
    poses first (``registry/symmetry.py``)."""
    axis = symmetry.axis_of(mesh[prompter.grasp]) if prompter.grasp in mesh else None
    return [steps.make_demo(i, symmetry.canonical_track(t, prompter.grasp, prompter.target, axis), prompter.grasp,
                            prompter.target, config, truth=t.truth)
            for i, t in enumerate(tracker)]


def judge_demos(filter, demos: list[Demo], tracker: list[PoseTrack], prompter: Prompts, task,
                mesh: dict[str, Mesh]) -> FilterVerdict:
    return filter.judge(demos, tracker, prompter, task, mesh)


def train_policy(policy, demos: list[Demo], filter: FilterVerdict, out_path: str) -> dict:
    return policy.train(steps.kept(demos, filter), out_path)


def evaluate_policy(evaluator, robot, grasp, policy, segmenter, tracker, trained: dict, mesh: dict,
                    prompter: Prompts, eval_task, eval):
    runner = policy.load(trained["path"])
    return evaluator.evaluate(eval_task, robot, runner, grasp, mesh, prompter, **eval, segmenter=segmenter,
                              tracker=tracker)


# -- the DAG --------------------------------------------------------------------------------------------
PARAMS = {"task", "eval_task", "prompt", "scene", "factor", "eval"}
DAG = [
    Node("capture", capture_scenes, kind="capture", inputs=("task",)),
    Node("prompter", expand_prompt, kind="prompter", inputs=("capture", "prompt")),
    Node("stereo_masks", segment_stereo, kind="segmenter", inputs=("capture", "prompter")),
    Node("mesh", reconstruct_meshes, kind="mesh", inputs=("capture", "stereo_masks", "prompter")),
    Node("video", generate_video, kind="video", inputs=("capture", "prompter", "task", "scene"), per_scene=True),
    Node("interpolator", interpolate_video, kind="interpolator", inputs=("video", "factor"), per_scene=True),
    Node("depth", estimate_depth, kind="depth", inputs=("interpolator",), per_scene=True),
    Node("calibrate", calibrate_depth, config="calibrate", inputs=("depth", "capture", "scene"), per_scene=True),
    Node("segmenter", segment_video, kind="segmenter", inputs=("interpolator", "prompter"), per_scene=True),
    Node("tracker", track_objects, kind="tracker",
         inputs=("interpolator", "depth", "calibrate", "segmenter", "mesh", "capture", "scene"), per_scene=True),
    Node("demos", make_demos, config="keyframes", inputs=("tracker", "prompter", "mesh")),
    Node("filter", judge_demos, kind="filter", inputs=("demos", "tracker", "prompter", "task", "mesh")),
    Node("trained", train_policy, kind="policy", inputs=("demos", "filter"), side_file=".pt"),
    Node("evaluate", evaluate_policy, kind="evaluator", uses=("robot", "grasp", "policy", "segmenter", "tracker"),
         inputs=("trained", "mesh", "prompter", "eval_task", "eval")),
]
validate(DAG, PARAMS)


def params(cfg: DictConfig, task: dict):
    """The config-derived inputs, by name (keyed by their values)."""
    scene_task = {k: v for k, v in task.items() if k not in EVAL_ONLY_TASK_KEYS}
    shared = {"task": scene_task, "eval_task": task, "prompt": task["prompt"],
              "factor": int(cfg.interpolation_factor), "eval": steps_eval(cfg)}
    return lambda scene: {**shared, "scene": scene}


def steps_eval(cfg: DictConfig) -> dict:
    return {"episodes": int(cfg.eval.episodes), "seed": int(cfg.eval.seed), "record_video": bool(cfg.eval.record_video)}


def run(cfg: DictConfig, dag: list[Node] = DAG, clock: Callable[[str], None] | None = None) -> dict:
    """Check everything that can be checked, then run the DAG (or a prefix of it: ``flows.bench_scale``)
    as one Prefect flow on the configured runner (``flows.runners``). ``clock`` is told "scenes" when the
    per-scene stage starts (every node before it has finished) and "end" when the last node has (before
    the runner shuts down)."""
    from flows.env import configure

    if "prefect" not in sys.modules:  # Prefect reads its home once, when imported: ``state_dir=`` moves it too
        os.environ.setdefault("MARIONETTE_HOME", str(Path(str(cfg.state_dir)).absolute()))
    configure()
    from flows.faults import RUN_PID

    os.environ[RUN_PID] = str(os.getpid())  # a fault in a worker process kills the run, not the worker alone
    from flows import checks, runners
    from flows.cache import NodeLog
    from flows.store import ArtifactStore

    settings = Settings(cfg)
    task = checks.before_work(cfg, dag, settings)
    runner = runners.options(cfg)
    store = ArtifactStore(Path(cfg.state_dir).absolute() / "artifacts")
    if n := store.remove_orphans():
        log.info("cache: removed %d half-written files of an interrupted run", n)
    nodes = NodeLog()
    t0 = time.perf_counter()

    import registry

    tick = clock or (lambda event: None)

    inputs = params(cfg, task)
    pipeline = Pipeline(dag, store, settings, inputs,
                        n_scenes=lambda refs: len(refs["capture"].load().scenes),
                        measure=lambda node: registry.metric(node.name), log=nodes, ship=runner.ship,
                        on_scenes=lambda: tick("scenes")).prepare()
    for node in dag:  # metric entry points loaded here, before any worker thread (a worker process: with its job)
        registry.metric(node.name)

    def dag_flow():
        refs = pipeline.run()
        tick("end")
        return refs

    refs = pipeline.stored()
    if refs is not None:
        log.info("cache: every node of the DAG is stored; nothing to run (no Prefect flow)")
        tick("end")
    else:
        from prefect import flow

        with runner.session():
            refs = flow(name=f"marionette-{cfg.task.name}", log_prints=False,
                        task_runner=runner.task_runner(int(cfg.workers)))(dag_flow)()
    return {"refs": refs, "nodes": nodes, "seconds": time.perf_counter() - t0, "task": task,
            "settings": settings, "params": inputs}


@hydra.main(config_path="../conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    from flows import report, sweep
    from flows.checks import RUN_ERRORS, quiet_libraries

    quiet_libraries()
    try:
        out = run(cfg)
    except RUN_ERRORS as e:
        if sweep.in_multirun():  # the sweep goes on; it ends with exit code 2 and the failed jobs
            sweep.record_failure(str(e))
            return float("nan")
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    return report.finish(cfg, out, DAG)


if __name__ == "__main__":
    from flows.preflight import main_guard

    main_guard()
    # the importable module's main, not this ``__main__`` copy's: worker processes (runner=dask,
    # hydra/launcher=joblib) then find the DAG's calls by name (the cache keys are the same either way)
    from flows import train

    train.main()
