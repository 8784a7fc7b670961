"""The DAG as data: each node declared once, and the machinery that runs such a table on Prefect.

A ``Node`` names its plugin kind (or none, for a fixed step), its inputs and its call. From that one
declaration the runner derives everything else, so the three cannot disagree:

- the call's arguments: the node's plugin (built from its config) or the step's config, then each input
  by name, loaded lazily from the artifact store when the call runs;
- the key: node name, plugin identity (name, version, code hash), the node's config, the code of the
  call itself, and for each input its key (a node) or its value (a parameter);
- the waits: the Prefect futures of the input nodes.

Inputs name either another node (its artifact) or a parameter (a value derived from the config:
``task``, ``scene`` ...). A node that ``per_scene`` runs once per initial scene; its per-scene inputs are
that scene's, and a node that is not per-scene receives a per-scene input as a list over scenes.
"""
from __future__ import annotations

import inspect
import threading
from dataclasses import dataclass
from typing import Any, Callable

import registry
from flows.cache import NodeLog, NodeRecord, node_key, node_task
from flows.jobs import Job, Param, Ref, Settings
from flows.store import ArtifactStore


@dataclass(frozen=True)
class Node:
    name: str
    call: Callable[..., Any]
    kind: str | None = None  # plugin kind; None: a fixed step whose config is ``cfg[config]``
    inputs: tuple[str, ...] = ()
    per_scene: bool = False
    config: str | None = None  # a fixed step's config section (``calibrate``, ``keyframes``)
    uses: tuple[str, ...] = ()  # further plugin kinds the call receives, after its own
    side_file: str | None = None  # suffix of a file the call writes beside its artifact (``out_path``)

    @property
    def stage(self) -> str:
        """What the per-node table calls it (two segmenter nodes are one stage)."""
        return self.kind or self.name


def order(dag: list[Node]) -> list[str]:
    """Stage names in DAG order (the per-node table and the benchmark read it)."""
    seen: list[str] = []
    for n in dag:
        if n.stage not in seen:
            seen.append(n.stage)
    return seen


def kinds(dag: list[Node]) -> list[str]:
    out: list[str] = []
    for n in dag:
        for k in ((n.kind,) if n.kind else ()) + n.uses:
            if k not in out:
                out.append(k)
    return out


def validate(dag: list[Node], params: set[str]) -> None:
    """Wiring errors, found at import: every input is an earlier node or a parameter, names are unique,
    and each call's parameters are exactly its plugin(s) or config, then its declared inputs (so a call
    cannot take anything its key does not contain)."""
    known: set[str] = set()
    for n in dag:
        if n.name in known or n.name in params:
            raise ValueError(f"DAG: node name '{n.name}' is used twice")
        for i in n.inputs:
            if i not in known and i not in params:
                raise ValueError(f"DAG: node '{n.name}' reads '{i}', which is neither an earlier node nor a parameter")
        lead = ((n.kind,) if n.kind else ("config",) if n.config else ()) + n.uses
        expected = len(lead) + len(n.inputs) + (1 if n.side_file else 0)
        sig = list(inspect.signature(n.call).parameters)
        if len(sig) != expected or sig[len(lead):len(lead) + len(n.inputs)] != list(n.inputs):
            raise ValueError(f"DAG: node '{n.name}': {n.call.__name__}{tuple(sig)} must take {len(lead)} "
                             f"plugin/config argument(s), then exactly its inputs {n.inputs}"
                             + (" and out_path" if n.side_file else ""))
        known.add(n.name)


def _fingerprint(plugin) -> str:
    """What the plugin reads from disk beyond its options (``Plugin.fingerprint``; "" for a stand-in)."""
    read = getattr(plugin, "fingerprint", None)
    return read() if callable(read) else ""


class Pipeline:
    """Runs a DAG table: one Prefect task per node (and per scene), keyed, cached and logged."""

    def __init__(self, dag: list[Node], store: ArtifactStore, settings: Settings,
                 params: Callable[[int | None], dict], n_scenes: Callable[[dict], int],
                 measure: Callable[[Node], Callable | None] = lambda node: None, log: NodeLog | None = None,
                 ship: Callable[["Job"], Callable] = lambda job: job, on_scenes: Callable[[], None] = lambda: None):
        self.dag, self.store, self.settings = dag, store, settings
        self.params, self.n_scenes, self.measure = params, n_scenes, measure
        self.on_scenes = on_scenes  # told when a run's per-scene stage starts (not ``stored``'s walk)
        self.log = log or NodeLog()
        self.ship = ship  # how a job is handed to the task runner (``flows.runners``: for another process)
        self._lock = threading.Lock()
        self._identity: dict[Node, dict] = {}

    def __reduce__(self):
        # Prefect sends the flow, and so a flow function that holds this, in every task's context to a
        # worker process, which never runs it: the worker gets a placeholder, not the plugins and locks
        return _elsewhere, ()

    # -- keys ---------------------------------------------------------------------------------------
    def prepare(self) -> "Pipeline":
        """Every node's code and plugin identity, and every plugin, made now, in one thread, before any
        worker runs (hashing parses source, building imports it; CPython 3.11's parser is not safe to
        run in several threads at once: "AST constructor recursion depth mismatch")."""
        for node in self.dag:
            self.identity(node)
        for kind in kinds(self.dag):
            self.settings.plugin(kind)
        return self

    def identity(self, node: Node) -> dict:
        if node not in self._identity:
            self._identity[node] = self._compute_identity(node)
        return self._identity[node]

    def _compute_identity(self, node: Node) -> dict:
        s = self.settings
        ident: dict[str, Any] = {"call": registry.function_hash(node.call)}
        for k in ((node.kind,) if node.kind else ()) + node.uses:
            ident[k] = {"plugin": registry.identity(k, s.name(k)), "options": s.options(k)}
            if node.kind == k and (files := _fingerprint(s.plugin(k))):
                ident[k]["files"] = files
        if node.config:
            ident["config"] = s.step_config(node.config)
        return ident

    def key(self, node: Node, inputs: dict[str, Any]) -> str:
        def key_of(v):
            return [key_of(x) for x in v] if isinstance(v, list) else v.key

        return node_key(node.name, self.identity(node), {k: key_of(v) for k, v in inputs.items()})

    # -- running ------------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Submit every node in table order; returns each node's Ref (a list for per-scene nodes)."""
        futures = self._each_node(lambda node, placed, scene: self.submit(node, placed, scene), self.on_scenes)
        return {name: [self.result(f) for f in fut] if isinstance(fut, list) else self.result(fut)
                for name, fut in futures.items()}

    def stored(self) -> dict[str, Any] | None:
        """An identical rerun without an orchestrator: every node's Ref (as ``run`` returns them, each
        node logged as a cache hit) when the store holds every entry the DAG needs, so that no Prefect
        server is started for a run with nothing to run; None, with nothing logged, once one is missing."""
        hits: list[NodeRecord] = []
        refs = self._each_node(lambda node, placed, scene: self._stored(node, placed, scene, hits))
        if refs is None:
            return None
        for rec in hits:
            self.log.add(rec)
        return refs

    def _each_node(self, place: Callable[[Node, dict, int | None], Any], at_scenes: Callable[[], None] = lambda: None
                   ) -> dict[str, Any] | None:
        """``place(node, placed so far, scene)`` for each node in table order, per scene for a per-scene
        node (the scenes counted once every node before them is placed); None once ``place`` gives None."""
        placed: dict[str, Any] = {}
        n = None
        for node in self.dag:
            if node.per_scene and n is None:
                n = self.n_scenes({k: self.result(v) for k, v in placed.items() if not isinstance(v, list)})
                at_scenes()
            made = [place(node, placed, i) for i in range(n)] if node.per_scene else place(node, placed, None)
            if made is None or (isinstance(made, list) and any(m is None for m in made)):
                return None
            placed[node.name] = made
        return placed

    def _stored(self, node: Node, refs: dict, scene: int | None, hits: list[NodeRecord]) -> Ref | None:
        key = self.key(node, self._inputs(node, refs, scene))
        if not self.store.has(node.name, key, node.side_file):
            return None
        record = self.store.record(node.name, key)
        hits.append(NodeRecord(node.stage, key, True, 0.0, record.get("metrics", {})))
        return Ref(node, key, self.store, record=record, keep=not node.per_scene)

    def _inputs(self, node: Node, futures: dict, scene: int | None) -> dict[str, Any]:
        return node_inputs(node, futures, self.params(scene), scene)

    def submit(self, node: Node, futures: dict, scene: int | None):
        pending = self._inputs(node, futures, scene)
        key = self.key(node, pending)
        waits = [f.future for v in pending.values() for f in (v if isinstance(v, list) else [v])
                 if isinstance(f, Submitted)]
        job = Job(node, key, {k: _refs(v) for k, v in pending.items()}, self.settings, self.store,
                  self.measure(node))
        label = node.name if scene is None else f"{node.name}-{scene}"
        fut = node_task(node.name, key, self.ship(job), self.store, label, waits,
                        side_file=node.side_file)
        return Submitted(node, key, fut, Ref(node, key, self.store, keep=not node.per_scene))

    def result(self, item):
        if isinstance(item, (Param, Ref)):
            return item
        record, hit = item.future_result()  # outside the lock: a worker may wait here
        with self._lock:
            if not item.logged:
                self.log.add(NodeRecord(item.node.stage, item.key, hit, 0.0 if hit else float(record["seconds"]),
                                        record.get("metrics", {})))
                item.ref.record, item.logged = record, True
        return item.ref


def node_inputs(node: Node, placed: dict, params: dict, scene: int | None) -> dict[str, Any]:
    """A node's inputs by name: each input node's result (that scene's, for a per-scene one) or a Param."""
    out: dict[str, Any] = {}
    for name in node.inputs:
        if name in placed:
            f = placed[name]
            out[name] = f[scene] if isinstance(f, list) and scene is not None else f
        else:
            out[name] = Param(params[name])
    return out


def _elsewhere() -> None:
    return None


def _refs(item):
    """What a job reads: a node's output as its Ref (its future is the task's wait), a parameter as is."""
    if isinstance(item, list):
        return [_refs(x) for x in item]
    return item.ref if isinstance(item, Submitted) else item


@dataclass
class Submitted:
    node: Node
    key: str
    future: Any
    ref: Ref
    logged: bool = False

    def future_result(self) -> tuple[dict, bool]:
        self.future.wait()
        state = self.future.state
        if state.is_failed() or state.is_crashed():
            state.result()  # re-raises the node's own exception
        record = state.result()
        # "shared": the artifact was there when the node ran (another run in this directory made it, or
        # Prefect's own record of it is gone): a hit as much as Prefect's
        return record, state.name == "Cached" or bool(record.get("shared"))
