"""The cached node: every node's output is keyed by a content hash and kept across runs.

Key = joblib.hash of (node name, plugin identity: name + version + module source hash, the node's
resolved config, the keys of its inputs). Prefect's cache (``cache_key_fn`` + persisted results) does the
bookkeeping; what Prefect persists is a small reference, while the artifact itself (arrays, meshes,
checkpoints) is written by ``ArtifactStore`` to a temporary name and renamed, so a killed run never
leaves a half-written entry and a rerun resumes from what was finished.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import joblib

from registry.files import atomic_path


def node_key(node: str, identity: dict, inputs: dict[str, Any]) -> str:
    return joblib.hash({"node": node, "identity": identity, "inputs": inputs})


class ArtifactStore:
    """Artifacts as files under ``root/<node>/<key>.joblib`` (compressed, written atomically)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def path(self, node: str, key: str, suffix: str = ".joblib") -> Path:
        return self.root / node / f"{key}{suffix}"

    def has(self, node: str, key: str, side_file: str | None = None) -> bool:
        """The entry is complete: its artifact and the side file its node writes (a checkpoint)."""
        return self.path(node, key).exists() and (side_file is None or self.path(node, key, side_file).exists())

    def put(self, node: str, key: str, obj: Any) -> Path:
        final = self.path(node, key)
        with atomic_path(final) as tmp:
            joblib.dump(obj, tmp, compress=("zlib", 1))
        return final

    def get(self, node: str, key: str) -> Any:
        return joblib.load(self.path(node, key))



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


def _run_node(node: str, key: str, compute: Callable[[], tuple[Any, dict]], store_root: str) -> dict:
    """Compute, store the artifact, and hand Prefect a small JSON record (time, quality metrics)."""
    t0 = time.perf_counter()
    obj, metrics = compute()
    seconds = time.perf_counter() - t0
    ArtifactStore(store_root).put(node, key, obj)
    return {"node": node, "key": key, "seconds": seconds, "metrics": {k: float(v) for k, v in metrics.items()}}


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
    return task_.submit(node, key, compute, str(store.root), wait_for=wait_for)
