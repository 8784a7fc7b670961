"""``python -m flows.table``: the seed-style success table (task x robot, successes/N), and the ablation
table (each real stage swapped for its oracle, one at a time).

Runs every task on every robot as one Hydra multirun (so the jobs share a parent MLflow run and each
task's policy is trained once and reused by the second robot), then writes the table as markdown and a
plot, with the failures counted by cause. The success table counts only runs with every stage real (the
defaults); ``--ablation`` adds ``oracle=none,tracker,mesh,segmenter,observe`` to the sweep and tabulates
each task and robot by the stage that read the simulator's truth.

    python -m flows.table                                  # all tasks in conf/task, panda and ur5, N = 20
    python -m flows.table --tasks place --robots panda,ur5 --episodes 5
    python -m flows.table --ablation --tasks insert,place --robots panda
"""
from __future__ import annotations

import argparse
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

from flows.preflight import group_choices


# the ablation's columns: the presets of conf/oracle that swap one real stage for its oracle
STAGES = ("tracker", "mesh", "segmenter", "observe")
MISSING = ("\n`-`: no finished run in MLflow (a job that stops, e.g. when the filter keeps too few demos to "
           "train on, logs none: the sweep's list of failed jobs says why)")


@lru_cache(maxsize=None)
def preset(name: str) -> frozenset:
    """The MLflow parameters (name, value) that ``oracle=name`` sets: a plugin choice in its defaults list
    (``override /tracker: sim`` -> ``params.tracker.name``) and every plain option it sets."""
    import yaml

    from flows.preflight import CONF
    from flows.tracking import flatten

    doc = yaml.safe_load((CONF / "oracle" / f"{name}.yaml").read_text()) or {}
    chosen = {f"params.{k.split('/')[-1]}.name": v for e in doc.pop("defaults", []) if isinstance(e, dict)
              for k, v in e.items()}
    return frozenset((k, str(v)) for k, v in {**chosen, **flatten(doc, "params.")}.items())


def swapped(run) -> str:
    """The oracle preset an MLflow run matches ("none": every stage real), or the presets it combines,
    joined by +. A preset may set more than its stage (oracle=tracker also has the rollout read the
    simulator, conf/oracle says why): a run that has exactly its settings is filed under it."""
    used = [s for s in STAGES if all(run.get(k) == v for k, v in preset(s))]
    union = frozenset().union(*(preset(s) for s in used))
    return next((s for s in used if preset(s) == union), "+".join(sorted(used, key=STAGES.index)) or "none")


def sweep(tasks: list[str], robots: list[str], episodes: int, extra: list[str]) -> None:
    cmd = [sys.executable, "-m", "flows.train", "-m", f"task={','.join(tasks)}", f"robot={','.join(robots)}",
           f"eval.episodes={episodes}", *extra]
    print("running:", " ".join(cmd), flush=True)
    if subprocess.run(cmd).returncode:  # a job that stops (no demo kept) is a cell without a run, not the end
        print("the sweep had failed jobs (listed above); tabulating the runs that finished", file=sys.stderr)


def collect(tracking_uri: str, experiment: str, tasks: list[str], robots: list[str]) -> dict:
    """Latest finished run per (task, robot, the stages it swapped for their oracles): successes,
    episodes, failures by cause."""
    import mlflow

    mlflow.set_tracking_uri(tracking_uri)
    exp = mlflow.get_experiment_by_name(experiment)
    df = mlflow.search_runs([exp.experiment_id], order_by=["attributes.start_time DESC"],
                            filter_string="metrics.success_rate >= 0")
    cells = {}
    for _, r in df.iterrows():
        key = (r.get("params.task"), r.get("tags.robot"), swapped(r))
        if key[0] in tasks and key[1] in robots and key not in cells:
            n = int(float(r["params.eval.episodes"]))
            causes = {c.split(".", 2)[-1]: int(r[c]) for c in df.columns
                      if c.startswith("metrics.failures.") and r[c] == r[c]}
            kept = r.get("metrics.demos_kept")
            cells[key] = {"ok": round(float(r["metrics.success_rate"]) * n), "n": n, "causes": causes,
                          "demos": None if kept is None or kept != kept else int(kept),
                          "run": r["run_id"], "commit": r.get("tags.marionette.commit") or "unknown"}
    return cells


def real(cells: dict) -> dict:
    """The cells of the runs with every stage real, keyed by (task, robot)."""
    return {(t, robot): c for (t, robot, swap), c in cells.items() if swap == "none"}


def markdown(cells: dict, tasks: list[str], robots: list[str]) -> str:
    lines = ["| robot | " + " | ".join(tasks) + " | total |", "|---|" + "---:|" * (len(tasks) + 1)]
    for robot in robots:
        row, ok, n = [], 0, 0
        for t in tasks:
            c = cells.get((t, robot))
            row.append(f"{c['ok']}/{c['n']}" if c else "-")
            if c:
                ok, n = ok + c["ok"], n + c["n"]
        lines.append(f"| {robot} | " + " | ".join(row) + f" | {ok}/{n} |")
    if any((t, robot) not in cells for t in tasks for robot in robots):
        lines.append(MISSING)
    kept = {t: c["demos"] for (t, _), c in sorted(cells.items()) if c.get("demos") is not None}
    if kept:
        lines.append("\ndemos kept by the filter (of the task's videos): "
                     + ", ".join(f"{t} {n}" for t, n in kept.items()))
    lines.append("\nfailures by cause:")
    for (t, robot), c in sorted(cells.items()):
        if c["causes"]:
            lines.append(f"- {t} / {robot}: " + ", ".join(f"{k} {v}" for k, v in sorted(c["causes"].items())))
    commits = sorted({c["commit"] for c in cells.values()})
    lines.append(f"\nmeasured at commit {', '.join(commits)}; MLflow runs (`mlflow.db`):")
    for (t, robot), c in sorted(cells.items()):
        lines.append(f"- {t} / {robot}: {c['run']}" + (f" (commit {c['commit']})" if len(commits) > 1 else ""))
    return "\n".join(lines)


def _demos(cell: dict) -> str:
    """" (n demos)": each swapped stage gives the policy its own demo set."""
    n = cell.get("demos")
    return "" if n is None else f" ({n} demo{'' if n == 1 else 's'})"


def ablation_markdown(cells: dict, tasks: list[str], robots: list[str]) -> str:
    """Task and robot by the one stage swapped for its oracle ("none": every stage real)."""
    stages = ["none", *STAGES]
    lines = ["| task | robot | " + " | ".join("all real" if s == "none" else f"oracle {s}" for s in stages) + " |",
             "|---|---|" + "---:|" * len(stages)]
    for t in tasks:
        for robot in robots:
            row = [f"{c['ok']}/{c['n']}{_demos(c)}" if (c := cells.get((t, robot, s))) else "-" for s in stages]
            lines.append(f"| {t} | {robot} | " + " | ".join(row) + " |")
    if any((t, robot, s) not in cells for t in tasks for robot in robots for s in stages):
        lines.append(MISSING)
    lines.append("\nfailures by cause:")
    for t in tasks:
        for robot in robots:
            for s in stages:
                c = cells.get((t, robot, s))
                if c and c["causes"]:
                    lines.append(f"- {t} / {robot} / {s}: " + ", ".join(f"{k} {v}" for k, v in sorted(c["causes"].items())))
    lines.append("\nMLflow runs (`mlflow.db`):")
    for (t, robot, s), c in sorted(cells.items()):
        if t in tasks and robot in robots and s in stages:
            lines.append(f"- {t} / {robot} / {s}: {c['run']} (commit {c['commit']})")
    return "\n".join(lines)


def plot(cells: dict, tasks: list[str], robots: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(1.4 * len(tasks) + 2, 3.5))
    w = 0.8 / len(robots)
    for i, robot in enumerate(robots):
        rates = [cells[(t, robot)]["ok"] / cells[(t, robot)]["n"] if (t, robot) in cells else 0 for t in tasks]
        ax.bar(np.arange(len(tasks)) + i * w, rates, w, label=robot)
    ax.axhline(0.8, color="gray", ls="--", lw=1)
    ax.set_xticks(np.arange(len(tasks)) + w * (len(robots) - 1) / 2, tasks)
    ax.set_ylim(0, 1.05), ax.set_ylabel("success rate"), ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default=",".join(group_choices("task")))
    ap.add_argument("--robots", default="panda,ur5")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--out", default="reports")
    ap.add_argument("--no-run", action="store_true", help="only collect the latest runs from MLflow")
    ap.add_argument("--ablation", action="store_true",
                    help="sweep oracle=none,tracker,mesh,segmenter,observe too, and write the ablation table")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    tasks, robots = a.tasks.split(","), a.robots.split(",")
    if not a.no_run:
        extra = ["oracle=" + ",".join(["none", *STAGES])] if a.ablation else []
        sweep(tasks, robots, a.episodes, extra + a.overrides)
    cells = collect("sqlite:///mlflow.db", "marionette", tasks, robots)
    out = Path(a.out)
    out.mkdir(exist_ok=True)
    if a.ablation:
        text = ablation_markdown(cells, tasks, robots)
        (out / "ablation.md").write_text(text + "\n")
        print(text)
        print(f"\nwritten: {out / 'ablation.md'}")
        return
    cells = real(cells)
    text = markdown(cells, tasks, robots)
    (out / "success_table.md").write_text(text + "\n")
    plot(cells, tasks, robots, out / "success_table.png")
    print(text)
    print(f"\nwritten: {out / 'success_table.md'}, {out / 'success_table.png'}")


if __name__ == "__main__":
    main()
