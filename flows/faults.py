"""Faults on purpose: ``python -m flows.faults`` kills runs with SIGKILL at chosen points, resumes them,
and checks that what they end with is what an uninterrupted run gives.

A point is a node run (node, key) and a phase of it, given to the run in ``MARIONETTE_FAULT``:
  ``start``    the entry's lock is held, nothing computed yet;
  ``during``   a random moment while it computes (a delay drawn from the reference run's time for it);
  ``written``  its artifact is in a temporary file, not yet renamed into place;
  ``stored``   its artifact is in place, Prefect has not recorded the task's result;
  ``report``   the MLflow run is open, its parameters logged, its metrics not (node and key unused).
The harness first runs the config uninterrupted in ``reference/``, then, in ``killed-<round>/``, starts
the same run again and again, each time with a point among the entries that directory still lacks
(the node kind hit least so far first, earlier in the DAG first), until none is left; then once with
``report``, and once to the end. It repeats rounds
until ``--points`` points were tried, then checks every round's directory: every entry of the
reference with the same contents (wall times aside) and no other, the same checkpoint weights, no
temporary file left, the MLflow database intact and its last run's success rate the reference's.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

ENV = "MARIONETTE_FAULT"
PHASES = ("start", "during", "written", "stored", "report")
# every node kind on little work (41-frame videos, 150 training steps): what the harness and the end-to-end
# tests run; it measures the machinery, not success (its 2 episodes mostly fail), so the tracker, the mesh
# and the rollout's observer are the oracles, cheaper than the real ones (tests/e2e/test_real_perception
# runs those end to end)
SMALL = ["task=place", "robot=panda", "capture.n_scenes=4", "video.n_frames=41", "eval.episodes=2",
         "evaluator.max_steps=15", "policy.train_steps=150", "policy.warmup_steps=25", "policy.batch_size=32",
         "video.failure_rate=0.0", "tracker=sim", "mesh=sim", "evaluator.observe=sim"]


# -- in the run: the hook -------------------------------------------------------------------------------
def reached(phase: str, node: str, key: str = "") -> None:
    """Called by the cache (and the report) at each phase; dies there if ``MARIONETTE_FAULT`` says so."""
    spec = os.environ.get(ENV)
    if not spec:
        return
    want, want_node, want_key, *delay = spec.split(":")
    if want_node != node or want_key not in ("", key):
        return
    if want == "during" and phase == "start":
        threading.Timer(float(delay[0]) if delay else 0.0, _die).start()
    elif want == phase:
        _die()


RUN_PID = "MARIONETTE_RUN_PID"  # the run's own process (``flows.train.run``), also in its worker processes


def _die() -> None:
    """SIGKILL the run: its process, and this one where this is a worker process of it (killing a worker
    alone would leave the run to fail the node, not die)."""
    run = int(os.environ.get(RUN_PID) or os.getpid())
    if run != os.getpid():
        with contextlib.suppress(ProcessLookupError):
            os.kill(run, signal.SIGKILL)
    os.kill(os.getpid(), signal.SIGKILL)


# -- what a directory holds, and what it says -----------------------------------------------------------
def artifact_content(path: Path) -> str:
    """What an artifact says, without what may differ between runs: wall times."""
    import joblib

    def scrub(x):
        if isinstance(x, dict):
            return {k: scrub(v) for k, v in x.items() if "seconds" not in k}
        if isinstance(x, (list, tuple)):
            return [scrub(v) for v in x]
        if hasattr(x, "__dict__") and not isinstance(x, type):
            return (type(x).__name__, scrub(vars(x)))
        return x

    return joblib.hash(scrub(joblib.load(path)))


def stored(home: Path) -> dict[tuple[str, str], float]:
    """(node, key) -> the seconds its node run took, for every finished entry under ``home``."""
    out = {}
    for f in (home / "artifacts").glob("*/*.joblib"):
        try:
            seconds = float(json.loads(f.with_suffix(".record.json").read_text()).get("seconds", 0.0))
        except (OSError, ValueError):
            seconds = 0.0
        out[(f.parent.name, f.stem)] = seconds
    return out


def differences(reference: Path, other: Path) -> list[str]:
    """What ``other``'s cache has that the reference's has not, or says otherwise (empty: the same)."""
    import torch

    ref, got = stored(reference), stored(other)
    problems = [f"{n}: entry {k[:8]} missing" for n, k in sorted(set(ref) - set(got))]
    problems += [f"{n}: entry {k[:8]} not in the reference (a key that differs)" for n, k in sorted(set(got) - set(ref))]
    for node, key in sorted(set(ref) & set(got)):
        a, b = (h / "artifacts" / node / f"{key}.joblib" for h in (reference, other))
        if artifact_content(a) != artifact_content(b):
            problems.append(f"{node}: entry {key[:8]} has other contents")
    for pt in (reference / "artifacts").glob("*/*.pt"):
        twin = other / "artifacts" / pt.parent.name / pt.name
        a, b = (torch.load(f, map_location="cpu", weights_only=True)["state_dict"] for f in (pt, twin))
        if a.keys() != b.keys() or not all(torch.equal(a[k], b[k]) for k in a):
            problems.append(f"{pt.parent.name}: checkpoint {pt.stem[:8]} has other weights")
    return problems


def leftovers(home: Path) -> list[Path]:
    """Temporary files of unfinished writes (``registry.files.atomic_path``) anywhere in the state."""
    return sorted(home.rglob(".*.tmp"))


def mlflow_state(db: Path) -> tuple[str, float | None]:
    """SQLite's integrity check of the MLflow store, and the success rate of its last finished run."""
    with sqlite3.connect(db) as con:
        check = con.execute("PRAGMA integrity_check").fetchone()[0]
    import mlflow

    mlflow.set_tracking_uri(f"sqlite:///{db}")
    runs = mlflow.search_runs(search_all_experiments=True, filter_string="metrics.success_rate >= 0",
                              order_by=["attributes.start_time DESC"], max_results=1)
    return check, None if runs.empty else float(runs.iloc[0]["metrics.success_rate"])


# -- the harness ----------------------------------------------------------------------------------------
@dataclass
class Point:
    round: int
    phase: str
    node: str
    key: str
    delay: float = 0.0
    outcome: str = ""  # "killed" or "finished" (the point was not reached: the run ended first)

    def spec(self) -> str:
        return f"{self.phase}:{self.node}:{self.key}:{self.delay:.3f}"


def train(cwd: Path, overrides: list[str], fault: str | None = None, timeout: float = 1800) -> int:
    """One run in ``cwd`` (its output in ``cwd/runs.log``), in a process group of its own: a run killed
    with SIGKILL leaves Prefect's server process behind (it is the run's child, not killed with it),
    and the harness kills what is left of the group, as a machine that went down would."""
    cwd.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MARIONETTE_HOME": str(cwd / ".marionette")}
    env.pop(ENV, None)
    if fault:
        env[ENV] = fault
    with open(cwd / "runs.log", "a") as out:
        out.write(f"\n=== {ENV}={fault or ''}\n")
        out.flush()
        proc = subprocess.Popen([sys.executable, "-m", "flows.train", *overrides], cwd=cwd, env=env,
                                stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            return proc.wait(timeout)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)


def choose(remaining: list[tuple[str, str]], hits: Counter, order: list[str], seconds: dict, rng) -> Point:
    """The entry of the node kind hit least so far (earlier in the DAG first), a phase drawn at random."""
    node = min({n for n, _ in remaining}, key=lambda n: (hits[n], order.index(n) if n in order else len(order)))
    keys = sorted(k for n, k in remaining if n == node)
    key = keys[int(rng.integers(len(keys)))]
    phase = str(rng.choice(PHASES[:-1]))  # "report" ends every round (``kill_and_resume``)
    delay = float(rng.uniform(0.0, max(seconds.get((node, key), 0.0), 0.05))) if phase == "during" else 0.0
    return Point(0, phase, node, key, delay)


def kill_and_resume(root: Path, overrides: list[str], n_points: int, seed: int, log=print) -> dict:
    import numpy as np

    rng = np.random.default_rng(seed)
    reference = root / "reference"
    t0 = time.perf_counter()
    if train(reference, overrides) != 0:
        raise SystemExit("error: the uninterrupted reference run failed")
    log(f"reference run: {time.perf_counter() - t0:.0f} s")
    ref_seconds = stored(reference / ".marionette")
    from flows.train import DAG

    order = [n.name for n in DAG]
    node_dirs = sorted({n for n, _ in ref_seconds}, key=lambda n: order.index(n) if n in order else len(order))
    points: list[Point] = []
    hits: Counter = Counter()
    rounds: list[dict] = []
    while len(points) < n_points:
        r = len(rounds)
        cwd = root / f"killed-{r}"
        while len(points) < n_points:
            remaining = sorted(set(ref_seconds) - set(stored(cwd / ".marionette")))
            if not remaining:
                break
            p = choose(remaining, hits, node_dirs, ref_seconds, rng)
            p.round = r
            rc = train(cwd, overrides, p.spec())
            p.outcome = "killed" if rc == -signal.SIGKILL else "finished" if rc == 0 else f"failed ({rc})"
            hits[p.node] += 1
            points.append(p)
            log(f"point {len(points):2d}: round {r}, {p.phase:7s} {p.node:12s} {p.key[:8]:8s} -> {p.outcome}")
            if p.outcome.startswith("failed"):
                raise SystemExit(f"error: the run with {ENV}={p.spec()} failed with exit code {rc}")
        p = Point(r, "report", "mlflow", "")  # every node stored, the MLflow run half logged
        rc = train(cwd, overrides, p.spec())
        p.outcome = "killed" if rc == -signal.SIGKILL else "finished" if rc == 0 else f"failed ({rc})"
        points.append(p)
        log(f"point {len(points):2d}: round {r}, report  (MLflow logging)       -> {p.outcome}")
        final = train(cwd, overrides)
        problems = [] if final == 0 else [f"the resumed run failed (exit code {final})"]
        problems += differences(reference / ".marionette", cwd / ".marionette")
        problems += [f"left behind: {p.relative_to(cwd)}" for p in leftovers(cwd / ".marionette")]
        check, rate = mlflow_state(cwd / "mlflow.db")
        _, ref_rate = mlflow_state(reference / "mlflow.db")
        if check != "ok":
            problems.append(f"mlflow.db: {check}")
        if rate != ref_rate:
            problems.append(f"success rate {rate} != the reference's {ref_rate}")
        rounds.append({"dir": str(cwd), "points": sum(p.round == r for p in points), "problems": problems})
        log(f"round {r}: resumed and finished; " + ("identical to the reference" if not problems
                                                    else "PROBLEMS: " + "; ".join(problems)))
    return {"points": points, "rounds": rounds, "kinds": sorted(hits), "seconds": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m flows.faults", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=24, help="kill points to try (default 24)")
    ap.add_argument("--seed", type=int, default=0, help="draws the points")
    ap.add_argument("--dir", default=None, help="where the runs go (default: a new temporary directory)")
    ap.add_argument("overrides", nargs="*", default=SMALL, help="the run's config (default: a small place/panda)")
    a = ap.parse_args(argv)
    root = Path(a.dir or tempfile.mkdtemp(prefix="marionette-faults-")).absolute()
    out = kill_and_resume(root, a.overrides, a.points, a.seed, log=lambda line: print(line, flush=True))
    pts = out["points"]
    by = Counter(p.outcome for p in pts)
    print(f"\n{len(pts)} points over {len(out['kinds'])} node kinds ({', '.join(out['kinds'])}), "
          f"phases {dict(Counter(p.phase for p in pts))}: {by['killed']} killed, {by['finished']} not reached")
    bad = [r for r in out["rounds"] if r["problems"]]
    print(f"{len(out['rounds'])} rounds, every one resumed to the reference's contents: {'yes' if not bad else 'NO'} "
          f"({out['seconds']:.0f} s, in {root})")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
