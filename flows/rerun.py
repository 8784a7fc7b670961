"""``python -m flows.rerun NODE task=align [--scenes 1,6] [--vs key=value ...] [overrides...]``: run one
node again on its stored inputs with the code and options of now, and print its quality per scene (the
node's metrics against the hidden truth), to see what a change to a stage does without running the DAG
after it.

The run's config is composed as ``flows.train`` composes it (the same overrides), and the DAG before the
node is run as ``flows.train`` would run it: from the cache where an earlier run stored it, else computed
and stored. ``--vs`` runs the node a second time with further overrides of its own options
(``--vs tracker.hold_tie=0``) and prints both side by side. The node's own results are not stored, and
nothing goes to MLflow.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from flows.checks import RUN_ERRORS
from flows.export import compose
from registry.options import InputError


class RerunError(InputError):
    """A bad command line: one line, exit code 2."""


def parse(argv: list[str]) -> tuple[str, list[int] | None, list[str], list[str]]:
    ap = argparse.ArgumentParser(prog="python -m flows.rerun", description=__doc__.splitlines()[0])
    ap.add_argument("node", help="the node to run again (tracker, segmenter, calibrate, ...)")
    ap.add_argument("--scenes", default=None, help="scene indices, comma-separated (default: all)")
    ap.add_argument("--vs", nargs="+", default=[], metavar="KEY=VALUE",
                    help="run the node again with these overrides too, and print both")
    a, overrides = ap.parse_known_args(argv)
    scenes = None
    if a.scenes is not None:
        try:
            scenes = sorted({int(s) for s in a.scenes.split(",") if s.strip()})
        except ValueError:
            raise RerunError(f"rerun: --scenes: comma-separated scene indices, got '{a.scenes}'") from None
    return a.node, scenes, overrides, a.vs


def the_node(name: str, dag):
    by_name = {n.name: n for n in dag}
    if name not in by_name:
        raise RerunError(f"rerun: no node '{name}' in the DAG (nodes: {', '.join(by_name)})")
    node = by_name[name]
    if node.side_file:
        raise RerunError(f"rerun: node '{name}' writes a file beside its artifact; run flows.train instead")
    return node


def rerun(argv: list[str]) -> tuple[list[str], list[dict]]:
    """``(labels, rows)``: per scene (or once, for a node that is not per-scene) the metrics of each
    label's run, ``{"scene", "<label>": {metric: value, "seconds": s}}``."""
    import registry
    from flows import checks
    from flows.dag import node_inputs
    from flows.jobs import Job, Settings
    from flows.store import ArtifactStore
    from flows.train import DAG, run

    name, scenes, overrides, vs = parse(argv)
    node = the_node(name, DAG)
    cfg = compose(overrides)
    before = DAG[:DAG.index(node)]
    out = run(cfg, dag=before)
    refs, params = out["refs"], out["params"]
    runs = {"now": out["settings"]}
    if vs:
        cfg_vs = compose(overrides + vs)
        settings_vs = runs["vs " + " ".join(vs)] = Settings(cfg_vs)
        checks.before_work(cfg_vs, DAG, settings_vs)
    n = len(refs["capture"].load().scenes) if node.per_scene else 1
    chosen = list(range(n)) if scenes is None or not node.per_scene else scenes
    if node.per_scene and chosen and chosen[-1] >= n:
        raise RerunError(f"rerun: --scenes: the run has {n} scenes (0..{n - 1}), got scene {chosen[-1]}")
    store = ArtifactStore(Path(str(cfg.state_dir)).absolute() / "artifacts")
    measure = registry.metric(node.name)
    rows = []
    for scene in chosen:
        at = scene if node.per_scene else None
        inputs = node_inputs(node, refs, params(at), at)
        row = {"scene": at}
        for label, settings in runs.items():
            t0 = time.perf_counter()
            _, metrics = Job(node, "rerun", inputs, settings, store, measure)()
            row[label] = {**metrics, "seconds": time.perf_counter() - t0}
        rows.append(row)
    return list(runs), rows


def table(labels: list[str], rows: list[dict]) -> str:
    """A markdown table: a row per scene and their mean, a column per metric and label."""
    names = sorted({k for r in rows for lab in labels for k in r[lab]} - {"seconds"}) + ["seconds"]
    cols = [(m, lab) for m in names for lab in labels]
    head = "| scene | " + " | ".join(m if len(labels) == 1 else f"{m} ({lab})" for m, lab in cols) + " |"
    lines = [head, "|---|" + "---:|" * len(cols)]
    for r in rows:
        cells = [_fmt(r[lab].get(m)) for m, lab in cols]
        lines.append(f"| {'-' if r['scene'] is None else r['scene']} | " + " | ".join(cells) + " |")
    if len(rows) > 1:
        means = [_fmt(np.mean([r[lab][m] for r in rows if m in r[lab]])) if any(m in r[lab] for r in rows) else ""
                 for m, lab in cols]
        lines.append("| mean | " + " | ".join(means) + " |")
    return "\n".join(lines)


def _fmt(v) -> str:
    return "" if v is None else f"{v:.4g}"


def main(argv: list[str] | None = None) -> None:
    try:
        labels, rows = rerun(sys.argv[1:] if argv is None else argv)
    except RUN_ERRORS as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    print(table(labels, rows))


if __name__ == "__main__":
    main()
