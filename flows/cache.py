"""The cached node: every node's output is keyed by a content hash and kept across runs.

Key = joblib.hash of (node name, plugin identity: name + version + module source hash, the node's
resolved config, the keys of its inputs). Prefect's cache (``cache_key_fn`` + persisted results) does the
bookkeeping; what Prefect persists is a small reference, while the artifact itself (arrays, meshes,
checkpoints) is written by ``ArtifactStore`` to a temporary name and renamed, so a killed run never
leaves a half-written entry and a rerun resumes from what was finished.
"""
from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import joblib
from prefect import task



def node_key(node: str, identity: dict | None, config: Any, inputs: list[str]) -> str:
    return joblib.hash({"node": node, "plugin": identity, "config": config, "inputs": list(inputs)})


class ArtifactStore:
    """Artifacts as files under ``root/<node>/<key>.joblib`` (compressed, written atomically)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def path(self, node: str, key: str, suffix: str = ".joblib") -> Path:
        return self.root / node / f"{key}{suffix}"

    def has(self, node: str, key: str) -> bool:
        return self.path(node, key).exists()

    def put(self, node: str, key: str, obj: Any) -> Path:
        final = self.path(node, key)
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=final.parent, prefix=f".{key}.", suffix=".tmp")
        os.close(fd)
        try:
            joblib.dump(obj, tmp, compress=("zlib", 1))
            os.replace(tmp, final)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        return final

    def get(self, node: str, key: str) -> Any:
        return joblib.load(self.path(node, key))

    def file(self, node: str, key: str, suffix: str) -> Path:
        """A side file of an entry (a checkpoint, a preview video); the writer must make it atomic."""
        p = self.path(node, key, suffix)
        p.parent.mkdir(parents=True, exist_ok=True)
        return p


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


@task(cache_key_fn=_key_fn, persist_result=True, result_serializer="json")
def _node_task(node: str, key: str, compute: Callable[[], Any], store_root: str,
               measure: Callable[[Any], dict] | None = None) -> dict:
    """Compute, store the artifact, and hand Prefect a small JSON record (time, quality metrics)."""
    t0 = time.perf_counter()
    obj = compute()
    seconds = time.perf_counter() - t0
    ArtifactStore(store_root).put(node, key, obj)
    metrics = {k: float(v) for k, v in (measure(obj) if measure else {}).items()}
    return {"node": node, "key": key, "seconds": seconds, "metrics": metrics}


@dataclass
class Ref:
    """A stored artifact: loaded only when a computation needs it, so a cached rerun reads no arrays."""

    node: str
    key: str
    store: ArtifactStore
    record: dict = field(default_factory=dict)
    _obj: Any = field(default=None, repr=False, compare=False)

    def load(self) -> Any:
        """The artifact, read once (the capture and the prompts are read by every per-scene node)."""
        if self._obj is None:
            self._obj = self.store.get(self.node, self.key)
        return self._obj

    @property
    def metrics(self) -> dict:
        return self.record.get("metrics", {})


@dataclass
class Pending:
    node: str
    key: str
    future: Any
    t0: float
    ref: "Ref | None" = None


class Runner:
    """Submits nodes to the cached Prefect task (the flow's task runner runs them in dependency order)
    and records, per node, wall time and cache hit."""

    def __init__(self, store: ArtifactStore, log: NodeLog | None = None):
        self.store = store
        self.log = log or NodeLog()
        self._submitted: list[Pending] = []

    def submit(self, node: str, key: str, compute: Callable[[], Any], *, after: list = (),
               label: str | None = None, measure: Callable[[Any], dict] | None = None) -> Pending:
        # a cache record whose artifact file was lost (deleted by hand) must be recomputed, not trusted
        task_ = _node_task.with_options(name=node, task_run_name=label or node,
                                        refresh_cache=not self.store.has(node, key))
        waits = [p.future for p in after if isinstance(p, Pending)]
        fut = task_.submit(node, key, compute, str(self.store.root), measure, wait_for=waits)
        pending = Pending(node, key, fut, time.perf_counter())
        self._submitted.append(pending)
        return pending

    def result(self, pending: Pending) -> Ref:
        if pending.ref is not None:
            return pending.ref
        pending.future.wait()
        state = pending.future.state
        if state.is_failed() or state.is_crashed():
            state.result()  # re-raises the node's own exception
        record = state.result()
        hit = state.name == "Cached"
        self.log.add(NodeRecord(pending.node, pending.key, hit, 0.0 if hit else float(record["seconds"]),
                                record.get("metrics", {})))
        pending.ref = Ref(pending.node, pending.key, self.store, record)
        return pending.ref

    def drain(self) -> None:
        """Wait for every submitted node (and record it), failing on the first failure."""
        for p in list(self._submitted):
            self.result(p)

    def run(self, node: str, key: str, compute: Callable[[], Any], **kw) -> Ref:
        return self.result(self.submit(node, key, compute, **kw))
