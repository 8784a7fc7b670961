"""``python -m flows.bench_scale``: how the per-scene stage scales with workers, on each runner.

Each measurement runs the DAG up to its last per-scene node (``video`` to ``tracker``) cold, in a fresh
temporary directory and a fresh process, and times the per-scene stage: from the moment every node before
it has finished to the moment its last node has (so neither the Prefect server's nor the cluster's start
and stop is in it, but on runner=dask a worker's first build of the per-scene nodes' plugins is; the
whole run's wall time is printed beside it). ``--multirun`` also times a 4-job
sweep (``policy.seed``, on a cache warmed by one job) with Hydra's sequential launcher and with
``hydra/launcher=joblib``.

    python -m flows.bench_scale                                   # 4 scenes; local and dask, 1 and 2 workers
    python -m flows.bench_scale --runners dask --workers 1,2,4 capture.n_scenes=8
    python -m flows.bench_scale --multirun
    python -m flows.bench_scale --single-threaded-nodes           # each node on one core: only the workers parallel

``--single-threaded-nodes`` pins each node to one thread (``LP_NUM_THREADS`` for Mesa's llvmpipe,
``OPENCV_FOR_THREADS_NUM``, ``OMP_NUM_THREADS``), to measure what the runners themselves scale to apart
from the nodes' own threads. Measured on a quiet 2-core machine at 48825c7 (4 place scenes): local
1.57x (1.56x single-threaded), dask 1.55x (1.85x single-threaded).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SMALL = ["task=place", "robot=panda", "capture.n_scenes=4", "video.failure_rate=0.0"]
# a job of the sweep: a short training and evaluation, so that the launchers' difference shows; every demo
# kept (on a small config the filter may keep none, and then there is nothing to train on)
SWEEP_JOB = ["filter=none", "eval.episodes=2", "evaluator.max_steps=25", "policy.train_steps=200",
             "policy.warmup_steps=50", "eval.record_video=false"]


def per_scene_prefix():
    """The DAG up to (and with) its last per-scene node."""
    from flows.train import DAG

    last = max(i for i, n in enumerate(DAG) if n.per_scene)
    return DAG[:last + 1]


def measure(runner: str, workers: int, overrides: list[str]) -> dict:
    """In this process (a fresh one, whose working directory is a fresh one): one cold run of the prefix."""
    from hydra import compose, initialize_config_dir

    from flows.preflight import CONF
    from flows.train import run

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=[*overrides, f"runner={runner}", f"workers={workers}"])
    marks: dict[str, float] = {}
    t0 = time.perf_counter()
    out = run(cfg, dag=per_scene_prefix(), clock=lambda event: marks.setdefault(event, time.perf_counter()))
    scene_keys = {r.key for n in per_scene_prefix() if n.per_scene for r in out["refs"][n.name]}
    return {"runner": runner, "workers": workers, "stage_s": marks["end"] - marks["scenes"],
            "run_s": time.perf_counter() - t0, "scenes": len(out["refs"]["video"]),
            "compute_s": sum(r.seconds for r in out["nodes"].records if r.key in scene_keys)}


SINGLE_THREADED = {"LP_NUM_THREADS": "1", "OPENCV_FOR_THREADS_NUM": "1", "OMP_NUM_THREADS": "1"}


def _fresh_env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_", "MARIONETTE_"))}
    return {**env, "MARIONETTE_HOME": str(home / ".marionette"), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def _child(runner: str, workers: int, overrides: list[str], single_threaded: bool = False) -> dict:
    home = Path(tempfile.mkdtemp(prefix="marionette-scale-"))
    env = {**_fresh_env(home), **(SINGLE_THREADED if single_threaded else {})}
    try:
        out = subprocess.run([sys.executable, "-m", "flows.bench_scale", "--measure", f"{runner}:{workers}", "--",
                              *overrides], cwd=home, env=env, capture_output=True, text=True)
        if out.returncode != 0:
            raise SystemExit(f"error: runner={runner} workers={workers} failed:\n{out.stderr[-3000:]}")
        return json.loads(out.stdout.strip().splitlines()[-1])
    finally:
        shutil.rmtree(home, ignore_errors=True)


def _train(cwd: Path, args: list[str]) -> float:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "flows.train", *args], cwd=cwd, env=_fresh_env(cwd),
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"error: flows.train {' '.join(args)} failed:\n{out.stderr[-3000:]}")
    return time.perf_counter() - t0


def multirun(overrides: list[str]) -> list[str]:
    """A 4-job sweep over ``policy.seed`` on a warmed cache (the demos shared, each job trains and
    evaluates), once per launcher, each in its own copy of the warmed directory."""
    base = Path(tempfile.mkdtemp(prefix="marionette-sweep-"))
    try:
        job = [*overrides, *SWEEP_JOB]
        (base / "warm").mkdir()
        _train(base / "warm", job)
        rows = []
        for launcher in ("basic", "joblib"):
            cwd = base / launcher
            shutil.copytree(base / "warm" / ".marionette", cwd / ".marionette")
            extra = ["hydra/launcher=joblib"] if launcher == "joblib" else []
            rows.append((launcher, _train(cwd, ["-m", *job, "policy.seed=1,2,3,4", *extra])))
    finally:
        shutil.rmtree(base, ignore_errors=True)
    (_, seq), (_, par) = rows
    return ["| launcher | 4-job sweep wall (s) |", "|---|---:|", f"| basic (sequential) | {seq:.1f} |",
            f"| joblib | {par:.1f} |", f"\nsequential / joblib: {seq / par:.2f}x"]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m flows.bench_scale", description=__doc__.split("\n\n")[0])
    ap.add_argument("--runners", default="local,dask", help="runners to measure (empty: the multirun only)")
    ap.add_argument("--workers", default="1,2", help="worker counts to measure (the first is the ratios' base)")
    ap.add_argument("--multirun", action="store_true", help="also time a 4-job sweep: sequential vs joblib")
    ap.add_argument("--single-threaded-nodes", action="store_true",
                    help="each node on one thread (renderer, OpenCV, OpenMP): the runners' own scaling")
    ap.add_argument("--measure", default=None, help=argparse.SUPPRESS)  # RUNNER:WORKERS, in a child process
    ap.add_argument("overrides", nargs="*", help=f"Hydra overrides (default: {' '.join(SMALL)})")
    a = ap.parse_args(argv)
    overrides = a.overrides or SMALL
    if a.measure:
        runner, workers = a.measure.split(":")
        print(json.dumps(measure(runner, int(workers), overrides)))
        return
    from flows.preflight import UsageError, check_overrides

    try:
        check_overrides(overrides)
    except UsageError as e:
        raise SystemExit(f"error: {e}")
    counts = [int(w) for w in a.workers.split(",")]
    rows = ["| runner | workers | per-scene stage wall (s) | speed-up | its nodes' compute (s) | whole run (s) |",
            "|---|---:|---:|---:|---:|---:|"]
    for runner in filter(None, a.runners.split(",")):  # --runners= : the multirun only
        base = None
        for w in counts:
            r = _child(runner, w, overrides, a.single_threaded_nodes)
            base = base or r["stage_s"]
            rows.append(f"| {runner} | {w} | {r['stage_s']:.1f} | {base / r['stage_s']:.2f}x | "
                        f"{r['compute_s']:.1f} | {r['run_s']:.1f} |")
            print(rows[-1], file=sys.stderr, flush=True)  # progress: a measurement takes minutes
    if len(rows) > 2:
        print(f"\n## per-scene stage, {r['scenes']} scenes ({' '.join(overrides)}), cold, "
              f"{os.cpu_count()} cores" + (", single-threaded nodes" if a.single_threaded_nodes else "")
              + "\n" + "\n".join(rows), flush=True)
    if a.multirun:
        print("\n## 4-job multirun (policy.seed=1,2,3,4), warmed cache\n" + "\n".join(multirun(overrides)))


if __name__ == "__main__":
    main()
