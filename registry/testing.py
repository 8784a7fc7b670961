"""Conformance checks a plugin can run on itself, built-in or out-of-tree (``pytest`` calls them):

    from registry.testing import check_plugin
    def test_my_tracker():
        check_plugin("tracker", "my_tracker", yaml="my_package/conf/tracker/my_tracker.yaml")

Each check raises ``AssertionError`` with a message that says what to fix.
"""
from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import registry
from registry.contracts import KINDS
from registry.options import defaults


def check_options(cls: type, yaml: str | Path | None = None) -> None:
    """``Options`` is a dataclass whose defaults build; the YAML (if given) holds only options, with the
    dataclass's defaults (the YAML is what users see: the two must not disagree)."""
    opts = cls.Options
    assert dataclasses.is_dataclass(opts), f"{cls.__name__}.Options must be a dataclass"
    cls.Options()  # every option has a usable default
    if yaml is None:
        return
    import yaml as pyyaml

    values = pyyaml.safe_load(Path(yaml).read_text()) or {}
    values.pop("name", None)
    fields = defaults(opts)
    unknown = sorted(set(values) - set(fields))
    assert not unknown, f"{yaml}: {', '.join(unknown)} not among {cls.__name__}.Options ({', '.join(fields)})"
    for k, v in values.items():
        d = fields[k]
        same = (list(d) == list(v)) if isinstance(d, (list, tuple)) and isinstance(v, (list, tuple)) else d == v
        if dataclasses.is_dataclass(d):
            same = dataclasses.asdict(d) == v
        assert same, f"{yaml}: {k} is {v!r} but {cls.__name__}.Options says {d!r}"


def check_contract(kind: str, cls: type) -> None:
    """The class implements its kind's contract: every abstract method, with the contract's parameters."""
    base = KINDS[kind]
    assert issubclass(cls, base), f"{cls.__name__} must subclass {base.__name__}"
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    assert not missing, f"{cls.__name__} does not implement {', '.join(missing)} of {base.__name__}"
    for name, member in inspect.getmembers(base, inspect.isfunction):
        if not getattr(member, "__isabstractmethod__", False):
            continue
        want = list(inspect.signature(member).parameters)
        got = list(inspect.signature(getattr(cls, name)).parameters)
        assert got[: len(want)] == want, f"{cls.__name__}.{name}{tuple(got)} must take {tuple(want)}"


def check_plugin(kind: str, name: str, yaml: str | Path | None = None) -> type:
    """The installed plugin ``name`` of ``kind``: found by its entry point, implements the contract,
    declares its options (in agreement with ``yaml``); returns its class."""
    cls = registry.plugin_class(kind, name)
    check_contract(kind, cls)
    check_options(cls, yaml)
    assert registry.identity(kind, name)["source"], f"{name}: no code hash"
    return cls
