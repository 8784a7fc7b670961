"""The plugin registry: entry points under ``marionette.<kind>``, looked up lazily.

``names(kind)`` lists installed plugins without importing any; ``load(kind, name, **options)`` imports
one and builds it. Built-in plugins are declared in ``pyproject.toml`` exactly as a third-party package
declares its own.
"""
from __future__ import annotations

import ast
import difflib
import hashlib
import importlib
import importlib.metadata as md
import importlib.util
import inspect
from functools import lru_cache

from registry.contracts import KINDS, Plugin

GROUP = "marionette.{kind}"


class UnknownPlugin(LookupError):
    """An unknown kind or plugin name; the message is one line meant for the user."""


@lru_cache(maxsize=None)
def _entry_points(kind: str) -> dict[str, md.EntryPoint]:
    return {ep.name: ep for ep in md.entry_points(group=GROUP.format(kind=kind))}


def refresh() -> None:
    """Forget cached entry points (after installing a plugin package in-process)."""
    _entry_points.cache_clear()


def names(kind: str) -> list[str]:
    _check_kind(kind)
    return sorted(_entry_points(kind))


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise UnknownPlugin(_unknown_line("plugin kind", kind, sorted(KINDS)))


def _unknown_line(what: str, name: str, choices: list[str]) -> str:
    close = difflib.get_close_matches(name, choices, n=1, cutoff=0.0)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return f"unknown {what} '{name}'; installed: {', '.join(choices) or '(none)'}{hint}"


def check(kind: str, name: str) -> None:
    """Raise ``UnknownPlugin`` (one line: kind, installed choices, closest match) without importing."""
    _check_kind(kind)
    if name not in _entry_points(kind):
        raise UnknownPlugin(_unknown_line(f"{kind} plugin", name, names(kind)))


def plugin_class(kind: str, name: str) -> type[Plugin]:
    check(kind, name)
    cls = _entry_points(kind)[name].load()
    base = KINDS[kind]
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise TypeError(f"{kind} plugin '{name}' ({cls!r}) does not implement {base.__name__}")
    return cls


def load(kind: str, name: str, **options) -> Plugin:
    return plugin_class(kind, name)(**options)


def _source(module_name: str) -> str:
    try:
        return inspect.getsource(importlib.import_module(module_name))
    except (OSError, TypeError, ImportError):
        return ""


def _local_imports(module_name: str, source: str) -> set[str]:
    """Modules of the same top-level package that ``source`` imports (``plugins.sim.world`` ...)."""
    top = module_name.split(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == top)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == top:
            found.add(node.module)
            if _is_package(node.module):  # "from plugins.sim import world" names a module
                found.update(f"{node.module}.{a.name}" for a in node.names
                             if importlib.util.find_spec(f"{node.module}.{a.name}") is not None)
    return found


def _is_package(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    return spec is not None and spec.submodule_search_locations is not None


@lru_cache(maxsize=None)
def code_hash(module_name: str) -> str:
    """Hash of a module's source and of every module of its own package it imports, transitively, so
    that a change in a helper module (``plugins/sim/world.py``) invalidates the plugins built on it."""
    seen: dict[str, str] = {}
    todo = [module_name]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen[name] = _source(name)
        todo.extend(_local_imports(name, seen[name]) - seen.keys())
    digest = hashlib.sha256()
    for name in sorted(seen):
        digest.update(name.encode() + b"\0" + seen[name].encode())
    return digest.hexdigest()[:16]


def identity(kind: str, name: str) -> dict[str, str]:
    """What of a plugin's code enters cache keys: its name, declared version and code hash."""
    cls = plugin_class(kind, name)
    return {"plugin": name, "version": str(getattr(cls, "version", "1")), "source": code_hash(cls.__module__)}
