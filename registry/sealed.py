"""Sealed truth: the audit that no plugin's decision reads the simulator's hidden record.

``truth`` fields carry the simulator's record for the metrics and the ``sim`` stand-ins (registry.artifacts).
With ``check_truth=true`` every other plugin receives its inputs with each ``truth`` replaced by a
``Sealed`` record: it can be passed along (into an output's ``truth``, as the interpolator does) but any
read (a key, a length, a truth test) raises ``TruthRead`` naming the plugin. What a plugin returns is
unsealed again, so the cache, the metrics and the steps between plugins see the record as usual.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

# the generative stand-ins and the capture that makes the record: the only plugins that may read it
MAY_READ = {"capture": "sim", "video": "sim", "depth": "sim"}


class TruthRead(RuntimeError):
    """A plugin read the simulator's hidden record."""


class Sealed(Mapping):
    __slots__ = ("_value", "_who")

    def __init__(self, value: dict, who: str):
        self._value, self._who = value, who

    def _refuse(self, *_a, **_k):
        raise TruthRead(f"{self._who} read the simulator's hidden record (truth); only the sim stand-ins "
                        f"({', '.join(f'{k}={v}' for k, v in MAY_READ.items())}) and the metrics may")

    __getitem__ = __iter__ = __len__ = __contains__ = __bool__ = get = keys = items = values = _refuse

    def __eq__(self, other):
        return self._refuse()

    __hash__ = None

    def __reduce__(self):  # a sealed record never reaches the cache
        return self._refuse()


def _map(obj: Any, fn) -> Any:
    if isinstance(obj, list):
        return [_map(x, fn) for x in obj]
    if isinstance(obj, tuple):
        return tuple(_map(x, fn) for x in obj)
    if isinstance(obj, dict) and not isinstance(obj, Sealed):
        return {k: _map(v, fn) for k, v in obj.items()}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type) and hasattr(obj, "truth"):
        return dataclasses.replace(obj, truth=fn(obj.truth))
    return obj


def seal(obj: Any, who: str) -> Any:
    """A copy of ``obj`` (artifacts, lists and dicts of them) whose truth records are sealed."""
    return _map(obj, lambda t: Sealed(t, who) if isinstance(t, dict) else t)


def unseal(obj: Any) -> Any:
    """The records a plugin passed along, readable again (nested in a new record too)."""
    def open_(t):
        if isinstance(t, Sealed):
            return t._value
        if isinstance(t, dict):
            return {k: open_(v) for k, v in t.items()}
        return t
    return _map(obj, open_)


class SealedPlugin:
    """A plugin whose calls see sealed truth; what they return is unsealed."""

    def __init__(self, plugin, who: str):
        self._plugin, self._who = plugin, who

    def __getattr__(self, name: str):
        attr = getattr(self._plugin, name)
        if not callable(attr) or name.startswith("_"):
            return attr

        def call(*args, **kwargs):
            out = attr(*seal(list(args), self._who), **{k: seal(v, self._who) for k, v in kwargs.items()})
            return unseal(out)
        return call
