"""The DAG table: wiring errors are found at import, keys follow inputs and code, the order is the table's."""
import pytest

import registry
from flows import dag as dag_mod
from flows.dag import Node, validate
from flows.train import DAG, PARAMS


def test_the_shipped_dag_is_wired():
    validate(DAG, PARAMS)
    assert dag_mod.order(DAG)[:2] == ["capture", "prompter"] and dag_mod.order(DAG)[-1] == "evaluator"


def _two(plugin, a):
    return a


def _reads_more(plugin, a, b):
    return a, b


def test_a_call_cannot_take_an_input_it_does_not_declare():
    with pytest.raises(ValueError, match="exactly its inputs"):
        validate([Node("a", _two, kind="filter", inputs=("task",)),
                  Node("b", _reads_more, kind="filter", inputs=("a",))], {"task"})


def test_an_input_must_be_an_earlier_node_or_a_parameter():
    with pytest.raises(ValueError, match="neither an earlier node"):
        validate([Node("b", _two, kind="filter", inputs=("later",))], {"task"})


class _Settings:
    def __init__(self, options, files=""):
        self._options, self._files = options, files

    def name(self, kind):
        return "trajectory"

    def options(self, kind):
        return self._options

    def step_config(self, section):
        return {}

    def plugin(self, kind):
        files = self._files

        class Reads:
            def fingerprint(self):
                return files
        return Reads()


def test_key_follows_inputs_options_and_call_code():
    node = Node("filter", _two, kind="filter", inputs=("a",))
    p = dag_mod.Pipeline([node], None, _Settings({"x": 1}), params=lambda s: {}, n_scenes=len)
    k = p.key(node, {"a": dag_mod.Param(1)})
    assert k == p.key(node, {"a": dag_mod.Param(1)})
    assert k != p.key(node, {"a": dag_mod.Param(2)})
    assert k != dag_mod.Pipeline([node], None, _Settings({"x": 2}), lambda s: {}, len).key(node, {"a": dag_mod.Param(1)})
    other = Node("filter", _reads_more, kind="filter", inputs=("a",))
    assert registry.function_hash(_two) != registry.function_hash(_reads_more)
    assert p.key(other, {"a": dag_mod.Param(1)}) != k
    # what the plugin reads from disk (a capture folder's contents) enters the key too
    edited = dag_mod.Pipeline([node], None, _Settings({"x": 1}, files="other contents"), lambda s: {}, len)
    assert edited.key(node, {"a": dag_mod.Param(1)}) != k
