"""Plugin options declared once: a dataclass per plugin whose fields are the options and whose defaults
are the ones users see in ``conf/<kind>/<name>.yaml`` (a test checks that the two agree).

``parse(cls, values, where)`` builds the dataclass from a config mapping and turns every problem (an
unknown key, a value of the wrong type, a value out of range) into one ``ConfigError`` line that names
the key, so a bad override fails at start, before any node runs.
"""
from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from typing import Any, Mapping


class InputError(ValueError):
    """Bad input found by a node (a prompt it cannot read, an image it cannot use); the message is one
    line naming the input and the stage. The run stops with exit code 2; what was computed stays cached."""


class ConfigError(InputError):
    """A bad config value or input file, found before any work; one line naming the key or file."""


@dataclasses.dataclass(frozen=True)
class NoOptions:
    """A plugin without options."""


def did_you_mean(name: str, choices) -> str:
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.0)
    return f"; did you mean '{close[0]}'?" if close else ""


def coerce(value: Any, hint: Any, key: str) -> Any:
    """``value`` as the annotated type (ints accepted where floats are declared), or ConfigError."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(value, a, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0] if errors else f"{key}: bad value {value!r}")
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
            return tuple(coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
        item = args[0] if args else Any
        out = [coerce(v, item, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if origin is dict or hint is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        return dict(value)
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if hint is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    if hint is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{key}: expected a string, got {value!r}")
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        return parse(hint, value, key)
    return value


def parse(cls: type, values: Mapping[str, Any] | None, where: str) -> Any:
    """``cls(**values)`` with every key checked against the fields and every value against its type.

    ``where`` prefixes the key in messages (``policy`` gives ``policy.horizon: expected an integer``).
    ``__post_init__`` may raise ValueError for a range check; it comes out as a ConfigError too."""
    values = dict(values or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(fields))
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: not an option{did_you_mean(unknown[0], fields)} "
                          f"(options: {', '.join(fields) or 'none'})")
    hints = typing.get_type_hints(cls)
    kwargs = {k: coerce(v, hints.get(k, Any), f"{where}.{k}") for k, v in values.items()}
    try:
        return cls(**kwargs)
    except ConfigError as e:  # from a range check in __post_init__: its key, under ``where``
        raise ConfigError(f"{where}.{e}") from None
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{where}: {e}") from None


def check(condition: bool, key: str, message: str) -> None:
    """For ``__post_init__`` range checks: ``check(self.horizon > 0, "horizon", "must be > 0")``."""
    if not condition:
        raise ConfigError(f"{key}: {message}")


def defaults(cls: type) -> dict[str, Any]:
    """Every option with its default (what the plugin's YAML must hold)."""
    out = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def as_dict(opts: Any) -> dict[str, Any]:
    return dataclasses.asdict(opts)


def plain(x: Any) -> Any:
    """OmegaConf containers (or any nested mapping / sequence) as plain dicts and lists."""
    try:
        from omegaconf import DictConfig, ListConfig, OmegaConf

        if isinstance(x, (DictConfig, ListConfig)):
            return OmegaConf.to_container(x, resolve=True)
    except ImportError:  # pragma: no cover
        pass
    if isinstance(x, Mapping):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    return x
