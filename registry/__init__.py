"""The plugin registry: entry points under ``marionette.<kind>``, looked up lazily.

``names(kind)`` lists installed plugins without importing any; ``load(kind, name, **options)`` imports
one and builds it. Built-in plugins are declared in ``pyproject.toml`` exactly as a third-party package
declares its own.
"""
from __future__ import annotations

import ast
import hashlib
import importlib
import importlib.metadata as md
import importlib.util
import inspect
import threading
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
    from registry.options import did_you_mean

    return f"unknown {what} '{name}'; installed: {', '.join(choices) or '(none)'}{did_you_mean(name, choices)}"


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


FIRST_PARTY = ("registry", "flows", "plugins")
_PARSE = threading.Lock()  # CPython 3.11's parser is not thread-safe ("AST constructor recursion depth")


def _parse(source: str) -> ast.AST:
    with _PARSE:
        return ast.parse(source)


@lru_cache(maxsize=None)
def _imports_of(module_name: str, source: str, is_pkg: bool, tops: tuple[str, ...]) -> frozenset[str]:
    """``_imports`` of a module's source, memoised by that source (as ``_code_text``)."""
    return frozenset(_imports(module_name, _parse(source), is_pkg, tops))


class CodeHashError(RuntimeError):
    """A module whose source cannot be read cannot be keyed: the cache would go stale silently."""


def _module_file(module_name: str) -> str:
    spec = importlib.util.find_spec(module_name)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        raise CodeHashError(f"cannot read the source of module '{module_name}' to key the cache "
                            f"(found {spec.origin if spec else 'nothing'})")
    return spec.origin


@lru_cache(maxsize=None)
def _code_text(source: str) -> str:
    """The code of a module without comments and docstrings (``ast.unparse`` drops comments; docstrings
    are removed from the tree first), so a change of wording does not invalidate the cache. Memoised by
    the source itself (never stale): every plugin's hash reads the shared modules again, and parsing
    them was most of an identical rerun's keying."""
    tree = _parse(source)
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                    and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return ast.unparse(tree)


def _resolve(module_name: str, is_pkg: bool, node: ast.ImportFrom) -> str | None:
    """Absolute name of an ``import from`` (relative imports resolved against ``module_name``)."""
    if node.level == 0:
        return node.module
    package = module_name if is_pkg else module_name.rpartition(".")[0]
    parts = package.split(".")
    if node.level - 1 >= len(parts):
        return None
    base = ".".join(parts[: len(parts) - (node.level - 1)])
    return f"{base}.{node.module}" if node.module else base


def _imports(module_name: str, tree: ast.AST, is_pkg: bool, tops: tuple[str, ...]) -> set[str]:
    """First-party modules ``tree`` imports (anywhere in it, function-level imports included)."""
    found: set[str] = set()

    def add(name: str | None) -> None:
        if name and name.split(".")[0] in tops:
            # ``import plugins.sim.world`` runs the packages above it too
            parts = name.split(".")
            for i in range(1, len(parts) + 1):
                found.add(".".join(parts[:i]))

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(a.name)
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module_name, is_pkg, node)
            add(base)
            if base and base.split(".")[0] in tops and _is_package(base):
                for a in node.names:  # "from plugins.sim import world" names a module
                    if a.name != "*" and importlib.util.find_spec(f"{base}.{a.name}") is not None:
                        add(f"{base}.{a.name}")
    return found


def _is_package(name: str) -> bool:
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return False
    return spec is not None and spec.submodule_search_locations is not None


@lru_cache(maxsize=None)
def code_hash(module_name: str) -> str:
    """Hash of a module's code and of every first-party module it imports, transitively: ``registry``,
    ``flows``, ``plugins`` and the module's own top-level package (a third-party plugin's), relative
    imports included, comments and docstrings ignored. Raises ``CodeHashError`` for unreadable source."""
    tops = tuple(sorted(set(FIRST_PARTY) | {module_name.split(".")[0]}))
    texts: dict[str, str] = {}
    todo = [module_name]
    while todo:
        name = todo.pop()
        if name in texts:
            continue
        path = _module_file(name)
        try:
            with open(path, encoding="utf-8") as f:
                source = f.read()
        except OSError as e:
            raise CodeHashError(f"cannot read the source of module '{name}' ({path}): {e}") from None
        texts[name] = _code_text(source)
        is_pkg = path.endswith("__init__.py")
        todo.extend(_imports_of(name, source, is_pkg, tops) - texts.keys())
    digest = hashlib.sha256()
    for name in sorted(texts):
        digest.update(name.encode() + b"\0" + texts[name].encode() + b"\0")
    return digest.hexdigest()[:16]


def identity(kind: str, name: str) -> dict[str, str]:
    """What of a plugin's code enters cache keys: its name, declared version and code hash."""
    cls = plugin_class(kind, name)
    return {"plugin": name, "version": str(getattr(cls, "version", "1")), "source": code_hash(cls.__module__)}


def parse_options(kind: str, name: str, options: dict) -> dict:
    """A plugin's options parsed by its ``Options`` (defaults filled in), without building the plugin:
    a bad key or value is a ``ConfigError`` naming it, before any work starts."""
    from registry.options import as_dict, parse

    return as_dict(parse(plugin_class(kind, name).Options, options, kind))


def value_hash(value) -> str:
    import joblib

    return joblib.hash(value)


def _names_used(code) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if hasattr(const, "co_names"):
            names |= _names_used(const)
    return names


def function_hash(fn, _seen: frozenset = frozenset()) -> str:
    """Hash of a function's code (comments and docstrings ignored) and of the first-party code it
    reaches through its globals: a module it names (``steps.calibrate``) by that module's
    ``code_hash``, a helper function of its own module by that helper's ``function_hash``."""
    import textwrap

    try:
        src = textwrap.dedent(inspect.getsource(fn))
    except (OSError, TypeError):
        raise CodeHashError(f"cannot read the source of {fn.__module__}.{fn.__qualname__} to key the cache") from None
    parts = [_code_text(src)]
    module = fn.__module__
    tops = tuple(sorted(set(FIRST_PARTY) | {module.split(".")[0]}))
    for name in sorted(_names_used(fn.__code__)):
        obj = fn.__globals__.get(name)
        if obj is None:
            continue
        if inspect.ismodule(obj) and obj.__name__.split(".")[0] in tops:
            parts.append(obj.__name__ + ":" + code_hash(obj.__name__))
        elif inspect.isfunction(obj) and obj.__module__ == module and obj is not fn and name not in _seen:
            parts.append(name + ":" + function_hash(obj, _seen | {fn.__name__}))
        elif (inspect.isfunction(obj) or inspect.isclass(obj)) and (obj.__module__ or "").split(".")[0] in tops:
            parts.append(name + ":" + code_hash(obj.__module__))
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:16]


@lru_cache(maxsize=None)
def metric(node: str):
    """The quality measure declared for a node under ``marionette.metrics`` (against a hidden truth),
    or None."""
    eps = {ep.name: ep for ep in md.entry_points(group="marionette.metrics")}
    return eps[node].load() if node in eps else None


def options_fields(kind: str, name: str) -> list[str]:
    """The option names a plugin declares (without importing more than its module)."""
    import dataclasses

    return [f.name for f in dataclasses.fields(plugin_class(kind, name).Options)]
