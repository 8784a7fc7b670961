"""Every built-in plugin passes the checks an out-of-tree plugin runs on itself (``registry.testing``),
and the checks catch what they are for."""
from dataclasses import dataclass
from pathlib import Path

import pytest

import registry
from registry.contracts import FilterPlugin, KINDS
from registry.testing import check_contract, check_options, check_plugin

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.mark.parametrize("kind,name", [(k, n) for k in KINDS for n in registry.names(k)])
def test_builtin_plugin_conforms(kind, name):
    if kind == "robot":  # one class, one YAML per arm, whose required keys have no default
        check_contract(kind, registry.plugin_class(kind, name))
        return
    check_plugin(kind, name, yaml=CONF / kind / f"{name}.yaml")


class _Forgetful(FilterPlugin):
    pass


class _WrongArgs(FilterPlugin):
    def judge(self, verdicts, tracks, task):
        return None


class _Opts(FilterPlugin):
    @dataclass(frozen=True)
    class Options:
        keep: int = 3

    def judge(self, demos, tracks, prompts, task, meshes):
        return None


def test_checks_catch_a_missing_method_wrong_parameters_and_a_disagreeing_yaml(tmp_path):
    with pytest.raises(AssertionError, match="does not implement judge"):
        check_contract("filter", _Forgetful)
    with pytest.raises(AssertionError, match="must take"):
        check_contract("filter", _WrongArgs)
    (tmp_path / "a.yaml").write_text("name: x\nkeep: 4\n")
    with pytest.raises(AssertionError, match="keep is 4 but"):
        check_options(_Opts, tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text("name: x\nkept: 3\n")
    with pytest.raises(AssertionError, match="kept not among"):
        check_options(_Opts, tmp_path / "b.yaml")
