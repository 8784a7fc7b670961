"""Every plugin's options are declared once: ``conf/<kind>/<name>.yaml`` holds exactly the fields of the
plugin's ``Options`` dataclass, each at the field's default (robots are configured by their YAMLs alone
and are left out)."""
import dataclasses

import pytest

import conf
import registry
from registry.contracts import KINDS, Plugin
from registry.options import NoOptions, defaults, parse, plain

CASES = sorted((kind, p.stem) for kind in KINDS if kind != "robot" for p in (conf.ROOT / kind).glob("*.yaml"))


def _declares_options(cls: type) -> bool:
    """``Options`` set on the plugin class or an ancestor below its kind's contract (NoOptions counts
    when it is set there explicitly)."""
    contract = KINDS[cls.kind]
    return any("Options" in vars(c) for c in cls.__mro__ if c not in (contract, Plugin) and issubclass(c, Plugin))


def _norm(v):
    return plain(dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v)


def test_every_kind_but_robot_has_a_yaml():
    assert {k for k, _ in CASES} >= {"capture", "prompter", "video", "interpolator", "depth", "segmenter", "mesh",
                                     "tracker", "filter", "grasp"}


@pytest.mark.parametrize("kind,name", CASES, ids=[f"{k}/{n}" for k, n in CASES])
def test_yaml_equals_options_defaults(kind, name):
    cls = registry.plugin_class(kind, name)
    if not _declares_options(cls):
        pytest.xfail(f"{kind}/{name}: {cls.__name__} declares no Options yet")
    yaml_opts = conf.options(kind, name)
    fields = {f.name for f in dataclasses.fields(cls.Options)} if cls.Options is not NoOptions else set()
    unknown = sorted(set(yaml_opts) - fields)
    assert not unknown, f"conf/{kind}/{name}.yaml: {unknown} not fields of {cls.__name__}.Options"
    missing = sorted(fields - set(yaml_opts))
    assert not missing, f"conf/{kind}/{name}.yaml lacks options {missing} of {cls.__name__}.Options"
    want = {k: _norm(v) for k, v in defaults(cls.Options).items()}
    differ = {k: (v, want[k]) for k, v in yaml_opts.items() if plain(v) != want[k]}
    assert not differ, f"conf/{kind}/{name}.yaml differs from the Options defaults (yaml, default): {differ}"
    parse(cls.Options, yaml_opts, kind)  # and the YAML's values have the declared types


def test_range_checks_name_the_key():
    from registry.options import ConfigError

    with pytest.raises(ConfigError, match=r"^capture\.n_scenes: must be >= 2"):
        registry.load("capture", "sim", n_scenes=1)
    with pytest.raises(ConfigError, match=r"^video\.failure_rate"):
        registry.load("video", "sim", failure_rate=1.5)
    with pytest.raises(ConfigError, match=r"^grasp\.n_samples"):
        registry.load("grasp", "antipodal", n_samples=0)
    with pytest.raises(ConfigError, match=r"^segmenter\.min_aera: not an option; did you mean 'min_area'"):
        registry.load("segmenter", "color", min_aera=3)
    with pytest.raises(ConfigError, match=r"^mesh\.foo: not an option"):
        registry.load("mesh", "sim", foo=1)
