"""Loading ``conf/task/<name>.yaml`` against its schema (plugins/sim/schema.py: one dataclass per block).

``load_task(task, source)`` checks a task against it and returns it as a plain dict with every optional
key filled in, so the code that reads a task indexes it (``task["release"]``) instead of guessing
defaults. Every problem is one ``ConfigError`` line naming the file and the key: an unknown key (with the
closest known one), a missing required key, a value of the wrong type or out of range, an unknown object
type, colour or final action, a ``success`` block that checks nothing, a goal the grasped object cannot
reach the target from. ``load_task`` is idempotent: a loaded task loads to itself.

Poses are written ``{xyz: [..], rpy: [..]}`` or ``{xyz: [..], yaw: ..}`` (radians, rpy extrinsic x-y-z);
a loaded task always has ``rpy`` (``yaw`` becomes ``rpy: [0, 0, yaw]``).
"""
from __future__ import annotations

import copy
import dataclasses
import json
import threading
import typing
from collections import OrderedDict
from typing import Any, Mapping

import numpy as np

from plugins.sim import objects
from plugins.sim.schema import FINAL_ACTIONS, POSE_TOLERANCES, RELEASES, TOLERANCES, Task
from registry import se3
from registry.options import ConfigError, coerce, did_you_mean, plain

GOAL_MARGIN = 0.02  # metres beyond the target's bounds (plus the grasped object's reach) a goal may lie
__all__ = ["FINAL_ACTIONS", "GOAL_MARGIN", "POSE_TOLERANCES", "RELEASES", "TOLERANCES", "Task", "goal_pose",
           "load_task", "read_task", "target_pose"]


# --------------------------------------------------------------------------------------------- parsing
def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _dataclass_of(hint) -> type | None:
    if dataclasses.is_dataclass(hint):
        return hint
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if len(args) == 1 and dataclasses.is_dataclass(args[0]) else None


def _build(cls: type, values: Any, path: str) -> Any:
    """``cls`` from a mapping: unknown and missing keys, types and range checks, each one line."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{path or 'task'}: expected a mapping, got {values!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in values:
        if k not in fields:
            raise ConfigError(f"{_join(path, str(k))}: unknown key{did_you_mean(k, fields)} "
                              f"(keys: {', '.join(fields)})")
    for k, f in fields.items():
        if k not in values and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{_join(path, k)}: required key missing")
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for k, v in values.items():
        sub = _dataclass_of(hints[k])
        if sub is None:
            kwargs[k] = coerce(v, hints[k], _join(path, k))
        else:  # a block; None where it is optional
            optional = v is None and type(None) in typing.get_args(hints[k])
            kwargs[k] = None if optional else _build(sub, v, _join(path, k))
    try:
        return cls(**kwargs)
    except ConfigError as e:  # a range check: its key, under this block
        msg = str(e)
        raise ConfigError(_join(path, msg) if not msg.startswith(":") else f"{path}{msg}") from None


def _finish(t: dict) -> dict:
    """Defaults that depend on other keys; keys that do not apply dropped."""
    for pose in (t["target"]["pose"], t["goal"]):
        yaw = pose.pop("yaw")
        if pose["rpy"] is None:
            pose["rpy"] = [0.0, 0.0, float(yaw or 0.0)]
    fa = t["final_action"]
    if fa["type"] == "tilt":
        fa["axis"] = fa["axis"] if fa["axis"] is not None else [0.0, 1.0, 0.0]
        fa["pivot"] = fa["pivot"] if fa["pivot"] is not None else [0.0, 0.0, 0.0]
        del fa["via"]
    else:
        fa["via"] = fa["via"] if fa["via"] is not None else list(t["goal"]["xyz"])
        for k in ("axis", "angle_deg", "pivot"):
            del fa[k]
    return t


def _check_goal(t: dict) -> None:
    """The grasped object at the goal must reach the target: the goal position lies within the target's
    bounds (object library mesh) grown by the grasped object's reach about its origin and a margin."""
    meshes = {}
    for role in ("grasp", "target"):
        try:
            meshes[role] = objects.mesh(t[role])
        except (ValueError, TypeError, KeyError, IndexError) as e:  # the builder refuses the dims
            raise ConfigError(f"{role}.dims: cannot build a '{t[role]['type']}' from {t[role]['dims']}: {e}") from None
    lo, hi = meshes["target"].bounds
    reach = float(np.max(np.linalg.norm(meshes["grasp"].vertices, axis=1)))
    p = np.asarray(t["goal"]["xyz"], dtype=float)
    gap = float(np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0)))
    if gap > reach + GOAL_MARGIN:
        raise ConfigError(f"goal.xyz: {[round(float(v), 4) for v in p]} lies {gap:.3f} m outside the target's bounds "
                          f"{np.round(lo, 3).tolist()} .. {np.round(hi, 3).tolist()} ('{t['target']['type']}', "
                          f"target frame); the grasped object reaches {reach:.3f} m (+ {GOAL_MARGIN} m margin)")


_CACHE: "OrderedDict[tuple[str, str], dict]" = OrderedDict()
_LOCK = threading.Lock()


def load_task(task: Mapping, source: str = "task", require_success: bool = True) -> dict:
    """``task`` (a ``conf/task`` YAML as a mapping, or an OmegaConf node) checked and with every default
    filled in, as a plain dict of lists and scalars. ``source`` names it in errors (the YAML's path).

    ``require_success=False`` accepts a task without its ``success`` block (``None`` then): what the
    demo-making nodes get (the flow leaves the evaluation-only keys out of their cache keys); the
    predicate itself always requires it. Raises ``ConfigError``: ``<source>: <key>: <problem>``, one line."""
    text = json.dumps(plain(task), sort_keys=True, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    key = (text, str(source))
    with _LOCK:
        hit = _CACHE.get(key)
    if hit is None:
        try:
            hit = _finish(plain(dataclasses.asdict(_build(Task, json.loads(text), ""))))
            _check_goal(hit)
        except ConfigError as e:
            raise ConfigError(f"{source}: {e}") from None
        with _LOCK:
            _CACHE[key] = hit
            while len(_CACHE) > 64:
                _CACHE.popitem(last=False)
    if require_success and hit["success"] is None:
        raise ConfigError(f"{source}: success: required key missing (the tolerances that judge an episode)")
    return copy.deepcopy(hit)


def read_task(name: str) -> dict:
    """``conf/task/<name>.yaml``, loaded."""
    import conf

    return load_task(conf.load("task", name), f"conf/task/{name}.yaml")


# ----------------------------------------------------------------------------------------------- poses
def goal_pose(task: Mapping) -> np.ndarray:
    """``T_target_grasp`` at the goal (``task.goal``)."""
    return se3.from_spec(task["goal"])


def target_pose(task: Mapping) -> np.ndarray:
    """``T_world_target`` from ``task.target.pose``."""
    return se3.from_spec(task["target"]["pose"])
