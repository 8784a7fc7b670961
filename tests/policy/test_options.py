"""The policy plugins' options: the YAML in conf/policy/ states exactly the dataclass's defaults."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from plugins.policy.spot import SpotPolicy
from registry.options import ConfigError, parse

CONF = Path(__file__).resolve().parents[2] / "conf" / "policy"


def yaml_mismatches(options_cls: type, yaml_path: Path) -> list[str]:
    """Every disagreement between a plugin YAML and its ``Options``, one line each: a YAML key that is
    not an option, an option the YAML leaves out, a value (read as Hydra reads it, coerced to the
    field's type) that differs from the field's default. ``name`` is the plugin's name, not an option."""
    conf = OmegaConf.to_container(OmegaConf.load(yaml_path), resolve=True)
    conf.pop("name", None)
    fields = {f.name: f for f in dataclasses.fields(options_cls)}
    problems = [f"{yaml_path.name}: {k}: not an option of {options_cls.__qualname__}"
                for k in conf if k not in fields]
    problems += [f"{yaml_path.name}: {k}: an option the YAML does not state" for k in fields if k not in conf]
    defaults = options_cls()
    for k in fields:
        if k not in conf:
            continue
        try:  # one key at a time, the others at their defaults: a bad value names its own key
            value = getattr(parse(options_cls, {k: conf[k]}, "yaml"), k)
        except ConfigError as e:
            problems.append(f"{yaml_path.name}: {e}")
            continue
        default = getattr(defaults, k)
        if value != default or type(value) is not type(default):
            problems.append(f"{yaml_path.name}: {k}: the YAML has {conf[k]!r}, the default is {default!r}")
    return problems


@pytest.mark.parametrize("name, cls", [("spot", SpotPolicy)])
def test_yaml_states_the_option_defaults(name, cls):
    assert yaml_mismatches(cls.Options, CONF / f"{name}.yaml") == []


def test_mismatches_are_found(tmp_path):
    text = (CONF / "spot.yaml").read_text()
    bad = tmp_path / "spot.yaml"
    bad.write_text(text.replace("horizon: 4 ", "horizon: 5 ").replace("lr: 1.0e-4", "lr: 2e-4")
                   .replace("seed: 0", "seed: 0\nno_such_key: 1").replace("progress_bar: true", "")
                   .replace("encoder_dims: [64, 64]", "encoder_dims: [64, 32]"))
    found = yaml_mismatches(SpotPolicy.Options, bad)
    assert len(found) == 5, found
    for key in ("horizon", "lr", "no_such_key", "progress_bar", "encoder_dims"):
        assert sum(f"spot.yaml: {key}:" in p or f"yaml.{key}:" in p for p in found) == 1, (key, found)
