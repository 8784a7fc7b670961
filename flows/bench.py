"""``python -m flows.bench``: the per-node wall-time table of a run, beside the seed's Table 4.3.

With ``--cold`` it first runs the main job in a fresh directory (a cold start) and then an identical
rerun (which must be all cache hits), and prints both tables and their wall times.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the seed's Table 4.3 (RTX 4090 + RTX 3090), per step: runs, total minutes
SEED = {"capture": (1, 1), "mesh": (2, 4), "video": (15, 12), "interpolator": (15, 1), "depth": (15, 5),
        "segmenter": (30, 9), "tracker": (30, 13), "policy": (1, 25)}
def stage_order() -> list[str]:
    """The stages in the order of the DAG (one table, read by the run, the report and this)."""
    from flows.dag import order
    from flows.train import DAG

    return order(DAG)


def latest_run(tracking_uri: str, experiment: str):
    import mlflow

    mlflow.set_tracking_uri(tracking_uri)
    exp = mlflow.get_experiment_by_name(experiment)
    if exp is None:
        raise SystemExit(f"error: no experiment '{experiment}' at {tracking_uri}; run python -m flows.train first")
    runs = mlflow.search_runs([exp.experiment_id], max_results=1, order_by=["attributes.start_time DESC"],
                              filter_string="metrics.success_rate >= 0")
    if runs.empty:
        raise SystemExit("error: no finished run yet")
    return runs.iloc[0]


def node_table(run) -> str:
    lines = ["| step | this run: time (s) | cache hit | seed (Table 4.3): runs, total |",
             "|---|---:|---:|---:|"]
    total = 0.0
    for node in stage_order():
        t = run.get(f"metrics.time.{node}")
        if t is None or t != t:
            continue
        total += t
        hit = run.get(f"metrics.cache_hit.{node}")
        seed = SEED.get(node)
        lines.append(f"| {node} | {t:.1f} | {hit:.0%} | " + (f"{seed[0]}, {seed[1]} min |" if seed else "- |"))
    lines.append(f"| total (compute) | {total:.1f} | | 1 h 10 min |")
    lines.append(f"\nwall time of the job: {run.get('metrics.wall_seconds', float('nan')):.1f} s, "
                 f"success rate {run.get('metrics.success_rate'):.2f}")
    return "\n".join(lines)


def run_job(cwd: Path, overrides: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "flows.train", *overrides], cwd=cwd, check=True,
                   env={**os.environ, "MARIONETTE_HOME": str(cwd / ".marionette")})
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cold", action="store_true", help="run the job cold in a fresh directory, then rerun it")
    ap.add_argument("--dir", default=None, help="directory for --cold (default: a new temporary one)")
    ap.add_argument("overrides", nargs="*", default=["task=place", "robot=panda"])
    a = ap.parse_args(argv)
    if a.cold:
        cwd = Path(a.dir or tempfile.mkdtemp(prefix="marionette-bench-")).absolute()
        cwd.mkdir(parents=True, exist_ok=True)
        cold = run_job(cwd, a.overrides)
        cold_table = node_table(latest_run(f"sqlite:///{cwd}/mlflow.db", "marionette"))
        warm = run_job(cwd, a.overrides)
        print("\n## cold run\n" + cold_table)
        print("\n## identical rerun\n" + node_table(latest_run(f"sqlite:///{cwd}/mlflow.db", "marionette")))
        print(f"\nprocess wall time: cold {cold:.1f} s, rerun {warm:.1f} s (in {cwd})")
    else:
        print(node_table(latest_run("sqlite:///mlflow.db", "marionette")))


if __name__ == "__main__":
    main()
