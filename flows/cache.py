"""The cached node: every node's output is keyed by a content hash and kept across runs.

Key = joblib.hash of (node name, plugin identity: name + version + module source hash, the node's
resolved config, the keys of its inputs). Prefect's cache (``cache_key_fn`` + persisted results) does the
bookkeeping; what Prefect persists is a small reference, while the artifact itself (arrays, meshes,
checkpoints) is written by ``flows.store.ArtifactStore`` to a temporary name and renamed, so a killed run never
leaves a half-written entry and a rerun resumes from what was finished.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import joblib

from flows import faults
from flows.store import ArtifactStore, entry_lock


def node_key(node: str, identity: dict, inputs: dict[str, Any]) -> str:
    return joblib.hash({"node": node, "identity": identity, "inputs": inputs})


@dataclass
class NodeRecord:
    node: str
    key: str
    hit: bool
    seconds: float
    metrics: dict = field(default_factory=dict)


@dataclass
class NodeLog:
    """Per-node wall time and cache hit of one run (the seed's Table 4.3, for this machine)."""

    records: list[NodeRecord] = field(default_factory=list)

    def add(self, rec: NodeRecord) -> None:
        self.records.append(rec)

    def metric_means(self) -> dict[str, float]:
        """Mean of each quality metric over the node runs that reported it."""
        vals: dict[str, list[float]] = {}
        for r in self.records:
            for k, v in r.metrics.items():
                vals.setdefault(k, []).append(v)
        return {k: sum(v) / len(v) for k, v in vals.items()}

    def metrics_by_node(self) -> dict[str, dict[str, float]]:
        """Mean of each quality metric per node, over its runs that reported it (DAG order kept by caller)."""
        vals: dict[str, dict[str, list[float]]] = {}
        for r in self.records:
            for k, v in r.metrics.items():
                vals.setdefault(r.node, {}).setdefault(k, []).append(v)
        return {n: {k: sum(v) / len(v) for k, v in m.items()} for n, m in vals.items()}

    def summary(self) -> dict[str, dict]:
        out: dict[str, dict] = {}
        for r in self.records:
            s = out.setdefault(r.node, {"runs": 0, "hits": 0, "seconds": 0.0})
            s["runs"] += 1
            s["hits"] += int(r.hit)
            s["seconds"] += r.seconds
        return out


def _key_fn(context, parameters) -> str:
    return parameters["key"]


def _run_node(node: str, key: str, compute: Callable[[], tuple[Any, dict]], store_root: str,
              side_file: str | None = None) -> dict:
    """Compute, store the artifact, and hand Prefect a small JSON record (time, quality metrics). Under
    the entry's lock: another run in the same directory computing it now is waited for, and its
    artifact taken (without its quality metrics, which that run logs), not computed a second time."""
    store = ArtifactStore(store_root)
    with entry_lock(Path(store_root), node, key):
        if store.has(node, key, side_file):
            return {**store.record(node, key), "node": node, "key": key, "seconds": 0.0, "shared": True}
        faults.reached("start", node, key)
        t0 = time.perf_counter()
        obj, metrics = compute()
        seconds = time.perf_counter() - t0
        record = {"node": node, "key": key, "seconds": seconds, "metrics": {k: float(v) for k, v in metrics.items()}}
        store.put(node, key, obj, record, side_file)
        faults.reached("stored", node, key)
    return record


@lru_cache(maxsize=None)
def _node_task():
    from prefect import task  # imported when a flow runs, after ``flows.env.configure``

    return task(cache_key_fn=_key_fn, persist_result=True, result_serializer="json")(_run_node)


def node_task(node: str, key: str, compute: Callable[[], tuple[Any, dict]], store: ArtifactStore, label: str,
              wait_for: list, side_file: str | None = None):
    """Submit one node run to the flow's task runner; Prefect's cache answers when the key is known.
    A record whose files were lost (deleted by hand, a checkpoint missing) is recomputed, not trusted."""
    task_ = _node_task().with_options(name=node, task_run_name=label,
                                    refresh_cache=not store.has(node, key, side_file))
    if side_file:
        store.path(node, key).parent.mkdir(parents=True, exist_ok=True)
    return task_.submit(node, key, compute, str(store.root), side_file, wait_for=wait_for)


# -- ``python -m flows.cache``: what the cache holds, and what no run needs -----------------------------
@dataclass(frozen=True)
class Entry:
    node: str
    key: str
    files: tuple[Path, ...]
    size: int  # bytes, all of the entry's files (the artifact and its side files)
    mtime: float


def entries(root: Path) -> list[Entry]:
    """Every stored artifact under ``root/<node>/``, its side files with it (``<key>.<suffix>``)."""
    found: dict[tuple[str, str], list[Path]] = {}
    for f in sorted(root.glob("*/*")) if root.is_dir() else []:
        if f.is_file() and not f.name.startswith("."):  # not a write in progress (``atomic_path``)
            found.setdefault((f.parent.name, f.name.split(".", 1)[0]), []).append(f)
    out = []
    for (node, key), files in found.items():
        stats = [f.stat() for f in files]
        out.append(Entry(node, key, tuple(files), sum(s.st_size for s in stats), max(s.st_mtime for s in stats)))
    return out


def referenced_keys(tracking_uri: str) -> tuple[set[str], int, int]:
    """The keys every MLflow run of the store used (its ``nodes.json``): (keys, runs read, runs without a
    record: logged before runs recorded their keys, or failed before the end)."""
    import mlflow
    from mlflow.tracking import MlflowClient

    from flows.report import NODE_KEYS

    mlflow.set_tracking_uri(tracking_uri)
    client = MlflowClient()
    keys, n_runs, unknown = set(), 0, 0
    experiments = [e.experiment_id for e in client.search_experiments()]
    for run in client.search_runs(experiments, max_results=50_000) if experiments else []:
        n_runs += 1
        try:
            record = mlflow.artifacts.load_dict(f"runs:/{run.info.run_id}/{NODE_KEYS}")
        except Exception:  # noqa: BLE001 -- no record (an old run, a sweep's parent): nothing to keep for it
            unknown += 1
            continue
        keys.update(k for ks in record.values() for k in ks)
    return keys, n_runs, unknown


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return ""


def _age(seconds: float) -> str:
    return f"{seconds / 86400:.1f} d" if seconds >= 86400 else f"{seconds / 3600:.1f} h"


def by_node(items: list[Entry], keep: set[str] | None, now: float) -> str:
    """A table: per node, entries, total size, the newest and the oldest entry's age, and (with ``keep``)
    how many entries no run references."""
    rows = ["| node | entries | size | newest | oldest |" + (" unreferenced |" if keep is not None else ""),
            "|---|---:|---:|---:|---:|" + ("---:|" if keep is not None else "")]
    nodes = sorted({e.node for e in items})
    for node in nodes + ["total"]:
        es = [e for e in items if node in (e.node, "total")]
        row = (f"| {node} | {len(es)} | {_size(sum(e.size for e in es))} | {_age(now - max(e.mtime for e in es))} "
               f"| {_age(now - min(e.mtime for e in es))} |")
        if keep is not None:
            free = [e for e in es if e.key not in keep]
            row += f" {len(free)} ({_size(sum(e.size for e in free))}) |"
        rows.append(row)
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    import argparse

    from flows.env import state_dir

    ap = argparse.ArgumentParser(prog="python -m flows.cache", description=(
        "List the cache by node (entries, size, age); 'gc' removes the entries no MLflow run references "
        "(a dry run unless --yes)."))
    ap.add_argument("command", nargs="?", choices=("list", "gc"), default="list")
    ap.add_argument("--state-dir", default=None, help="default: $MARIONETTE_HOME or .marionette")
    ap.add_argument("--tracking-uri", default="sqlite:///mlflow.db", help="the runs' MLflow store")
    ap.add_argument("--yes", action="store_true", help="gc: remove them (without it, only list them)")
    args = ap.parse_args(argv)
    root = Path(args.state_dir or state_dir()) / "artifacts"
    items, now = entries(root), time.time()
    if not items:
        print(f"{root}: no cache entries")
        return 0
    keep = None
    if args.command == "gc":
        keep, n_runs, unknown = referenced_keys(args.tracking_uri)
        print(f"{n_runs} MLflow runs in {args.tracking_uri} reference {len(keep)} keys"
              + (f"; {unknown} runs have no record of their keys (older runs, failed runs, sweep parents)"
                 if unknown else ""))
    print(by_node(items, keep, now))
    if keep is None:
        return 0
    free = [e for e in items if e.key not in keep]
    total = _size(sum(e.size for e in free))
    if not args.yes:
        print(f"dry run: {len(free)} entries ({total}) would be removed; add --yes to remove them")
        return 0
    for e in free:
        for f in e.files:
            f.unlink(missing_ok=True)
    print(f"removed {len(free)} entries ({total})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
