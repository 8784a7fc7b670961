"""The plugin registry: entry points under ``marionette.<kind>``, looked up lazily.

``names(kind)`` lists installed plugins without importing any; ``load(kind, name, **options)`` imports
one and builds it. Built-in plugins are declared in ``pyproject.toml`` exactly as a third-party package
declares its own.
"""
from __future__ import annotations

import difflib
import hashlib
import importlib.metadata as md
import inspect
import sys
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


def identity(kind: str, name: str) -> dict[str, str]:
    """What of a plugin's code enters cache keys: its name, declared version and module source hash."""
    cls = plugin_class(kind, name)
    module = sys.modules[cls.__module__]
    try:
        source = inspect.getsource(module)
    except (OSError, TypeError):
        source = ""
    return {
        "plugin": name,
        "version": str(getattr(cls, "version", "1")),
        "source": hashlib.sha256(source.encode()).hexdigest()[:16],
    }
