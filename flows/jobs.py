"""What one node run reads and runs, the same in a thread of this process or in a worker process of a
cluster: its inputs as ``Ref`` (a stored artifact) or ``Param`` (a config value), the run's ``Settings``
(the plugins, built once per run and process) and the ``Job`` itself. ``flows.dag`` makes them."""
from __future__ import annotations

import threading
import uuid
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import registry
from flows.store import ArtifactStore
from registry.options import plain
from registry.sealed import MAY_READ, SealedPlugin

if TYPE_CHECKING:
    from flows.dag import Node


@dataclass
class Ref:
    """A stored artifact, loaded only when a call needs it (a cached rerun reads no arrays). Shared
    artifacts (the capture, the prompts) are kept once read; per-scene ones are read per use."""

    node: Node
    key: str
    store: ArtifactStore
    record: dict = field(default_factory=dict)
    keep: bool = False
    _obj: Any = field(default=None, repr=False)

    def load(self) -> Any:
        if self._obj is not None:
            return self._obj
        obj = self.store.get(self.node.name, self.key)
        if self.node.side_file:  # what the call wrote beside it (the checkpoint) comes with it
            obj = {**obj, "path": str(self.store.path(self.node.name, self.key, self.node.side_file))}
        if self.keep:
            self._obj = obj
        return obj

    def __getstate__(self) -> dict:
        # sent to a worker process without what this process has read: the worker reads the shared store
        return {**self.__dict__, "_obj": None}


@dataclass
class Param:
    """A config-derived input: keyed by its value."""

    value: Any

    @property
    def key(self) -> str:
        return registry.value_hash(self.value)

    def load(self) -> Any:
        return self.value


class Settings:
    """What the nodes are built from: one config (``cfg[kind]`` holds ``name`` and the plugin's options;
    a fixed step's section holds its config). Plugins are built once per run."""

    def __init__(self, cfg):
        self.cfg = cfg
        self._plugins: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._token = uuid.uuid4().hex

    def __reduce__(self):
        # in a worker process: the config (resolved here, where ``oc.env`` means this run's environment)
        # and one Settings per run and process, so that each worker builds a run's plugins once
        from omegaconf import OmegaConf

        return _settings_in_worker, (self._token, OmegaConf.to_container(self.cfg, resolve=True))

    def name(self, kind: str) -> str:
        return str(self.cfg[kind].name)

    def raw_options(self, kind: str) -> dict:
        return {k: v for k, v in plain(self.cfg[kind]).items() if k != "name"}

    def options(self, kind: str) -> dict:
        """The plugin's options as parsed (defaults filled in): what enters the key."""
        return registry.parse_options(kind, self.name(kind), self.raw_options(kind))

    def plugin(self, kind: str):
        with self._lock:
            if kind not in self._plugins:
                p = registry.load(kind, self.name(kind), **self.raw_options(kind))
                if self.cfg.get("check_truth") and MAY_READ.get(kind) != self.name(kind):
                    p = SealedPlugin(p, f"{kind}={self.name(kind)}")
                self._plugins[kind] = p
            return self._plugins[kind]

    def step_config(self, section: str) -> dict:
        return plain(self.cfg[section])


_WORKER_SETTINGS: dict[str, Settings] = {}


def _settings_in_worker(token: str, cfg: dict) -> Settings:
    """A worker process's Settings of one run, built on its first job; a third run's replaces the oldest
    (and lets its plugins go)."""
    if token not in _WORKER_SETTINGS:
        from omegaconf import OmegaConf

        while len(_WORKER_SETTINGS) >= 2:  # two runs may share a cluster; older ones' plugins are let go
            _WORKER_SETTINGS.pop(next(iter(_WORKER_SETTINGS)))
        settings = Settings(OmegaConf.create(cfg))
        settings._token = token
        _WORKER_SETTINGS[token] = settings
    return _WORKER_SETTINGS[token]



@dataclass
class Job:
    """One node run, self-contained: the call, its plugin(s) or config, and its inputs as Refs to the
    store, so that it runs the same in a thread of this process or in a worker process of a cluster
    (the task runner has waited for its inputs before it starts)."""

    node: Node
    key: str
    inputs: dict[str, Any]  # per input: a Param, a Ref, or a list of Refs (a per-scene input, gathered)
    settings: Settings
    store: ArtifactStore
    measure: Callable | None = None  # quality against the hidden truth (``registry.metric``)

    def __call__(self) -> tuple[Any, dict]:
        args = {k: ([x.load() for x in v] if isinstance(v, list) else v.load()) for k, v in self.inputs.items()}
        s, node = self.settings, self.node
        first = [s.plugin(node.kind)] if node.kind else [s.step_config(node.config)] if node.config else []
        extra = {"out_path": str(self.store.path(node.name, self.key, node.side_file))} if node.side_file else {}
        out = node.call(*first, *[s.plugin(k) for k in node.uses], **args, **extra)
        metrics = self.measure(out, args) if self.measure else {}
        return out, metrics
