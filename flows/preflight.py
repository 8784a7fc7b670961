"""Checks of the command line made before Hydra composes anything, so that a typo fails at once with
one line (what was wrong, the choices, the closest match) and exit code 2, never a traceback."""
from __future__ import annotations

import sys
from pathlib import Path

import registry
from registry.contracts import KINDS
from registry.options import did_you_mean

CONF = Path(__file__).resolve().parent.parent / "conf"
GROUPS_WITHOUT_PLUGIN = ("task", "robot", "runner")


class UsageError(ValueError):
    pass


def group_choices(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def check_overrides(args: list[str]) -> None:
    """Raise UsageError for a malformed override, an unknown task or robot, or an unknown plugin."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    overrides = [a for a in args if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(overrides)
    except OverrideParseException as e:
        first = str(e).strip().splitlines()[0]
        raise UsageError(f"malformed override: {first}") from None
    external_conf = any(o.key_or_group.startswith("hydra.searchpath") for o in parsed)
    chosen = {o.key_or_group: str(o.value()) for o in parsed
              if "." not in o.key_or_group and not o.is_sweep_override() and o.key_or_group in (*KINDS, "runner")}
    for o in parsed:
        group = o.key_or_group
        if "." in group and not external_conf and o.is_add() is False and not o.is_force_add():
            _check_option(group, chosen)
            _check_runner_option(group, chosen)
        if "." in group or group.startswith("hydra") or o.is_delete():
            continue
        values = [str(v) for v in o.sweep_iterator()] if o.is_sweep_override() else [str(o.value())]
        for name in values:
            if group in GROUPS_WITHOUT_PLUGIN:
                choices = group_choices(group)
                if name not in choices and not external_conf:
                    raise UsageError(f"unknown {group} '{name}'; available: {', '.join(choices)}{did_you_mean(name, choices)}")
            elif group in KINDS:
                try:
                    registry.check(group, name)
                except registry.UnknownPlugin as e:
                    raise UsageError(str(e)) from None
                if name not in group_choices(group) and not external_conf:
                    raise UsageError(f"{group} plugin '{name}' is installed but has no config "
                                     f"conf/{group}/{name}.yaml; add one, or pass hydra.searchpath=[pkg://<its package>.conf]")


def default_choice(group: str) -> str | None:
    import yaml

    for item in yaml.safe_load((CONF / "train.yaml").read_text())["defaults"]:
        if isinstance(item, dict) and group in item:
            return str(item[group])
    return None


def _plugin_of(group: str, choice: str) -> str | None:
    """The plugin a config file names (``conf/robot/ur5.yaml`` names ``urdf``)."""
    import yaml

    path = CONF / group / f"{choice}.yaml"
    if not path.exists():
        return None
    return str((yaml.safe_load(path.read_text()) or {}).get("name", choice))


def _check_option(key: str, chosen: dict[str, str]) -> None:
    """``grasp.n_sampels=5`` or ``robot.ik.restart=3``: a plugin option that does not exist, named with
    the closest one (Hydra's own message for it is a traceback-like block)."""
    import dataclasses
    import typing

    kind, *path = key.split(".")
    choice = chosen.get(kind) or default_choice(kind)
    name = _plugin_of(kind, choice) if choice else None
    if kind not in KINDS or name is None or path[0] == "name":
        return
    try:
        schema = registry.plugin_class(kind, name).Options
    except (registry.UnknownPlugin, ImportError, TypeError):
        return
    for depth, option in enumerate(path):
        if not dataclasses.is_dataclass(schema):
            return  # a free-form mapping or a list below here
        fields = {f.name: f for f in dataclasses.fields(schema)}
        if option not in fields:
            where = ".".join([kind, *path[:depth + 1]])
            raise UsageError(f"{where}: not an option of {kind} plugin '{name}'{did_you_mean(option, fields)} "
                             f"(options: {', '.join(fields)})")
        hint = typing.get_type_hints(schema).get(option)
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        schema = args[0] if args and dataclasses.is_dataclass(args[0]) else hint


def _check_runner_option(key: str, chosen: dict[str, str]) -> None:
    """``runner.adress=...``: not an option of the chosen runner (``flows.runners``)."""
    import dataclasses

    from flows.runners import RUNNERS

    group, option, *_ = key.split(".") + [""]
    name = chosen.get("runner") or default_choice("runner")
    if group != "runner" or option == "name" or name not in RUNNERS:
        return
    fields = [f.name for f in dataclasses.fields(RUNNERS[name])]
    if option not in fields:
        raise UsageError(f"runner.{option}: not an option of runner '{name}'{did_you_mean(option, fields)} "
                         f"(options: {', '.join(fields) or 'none'})")


def main_guard(argv: list[str] | None = None) -> None:
    try:
        check_overrides(sys.argv[1:] if argv is None else argv)
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
