"""Cache keys follow the code: a helper two imports away (relative or absolute) changes the hash; a
comment or a docstring does not; an unreadable module is an error, not an empty string."""
import sys
import textwrap

import pytest

import registry


@pytest.fixture
def pkg(tmp_path, monkeypatch):
    root = tmp_path / "mypkg"
    root.mkdir()
    (root / "__init__.py").write_text("")
    (root / "plugin.py").write_text("from .middle import f\n\ndef run():\n    return f()\n")
    (root / "middle.py").write_text("from mypkg import helper\n\ndef f():\n    return helper.g()\n")
    (root / "helper.py").write_text('"""Helper."""\n\ndef g():\n    """Return one."""\n    return 1  # one\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    yield root
    for m in [m for m in sys.modules if m.startswith("mypkg")]:
        del sys.modules[m]


def _hash(module="mypkg.plugin"):
    registry.code_hash.cache_clear()
    return registry.code_hash(module)


def test_helper_two_imports_away_changes_the_hash(pkg):
    before = _hash()
    (pkg / "helper.py").write_text('"""Helper."""\n\ndef g():\n    """Return one."""\n    return 2  # one\n')
    assert _hash() != before


def test_comments_and_docstrings_do_not_change_the_hash(pkg):
    before = _hash()
    (pkg / "helper.py").write_text(textwrap.dedent('''\
        """Another module docstring."""

        def g():
            """Another function docstring, and a comment below."""
            # nothing changed but words
            return 1
        '''))
    assert _hash() == before


def test_first_party_helpers_are_followed():
    """A plugin's hash covers registry modules it reaches (se3, artifacts): a stale demo cannot hide there."""
    registry.code_hash.cache_clear()
    seen = registry._imports("plugins.filter.trajectory",
                             __import__("ast").parse(open("plugins/filter/trajectory.py").read()), False,
                             registry.FIRST_PARTY)
    assert {"registry.se3", "registry.artifacts", "registry.contracts"} <= seen


def test_unreadable_source_is_an_error(pkg):
    """A module shipped as bytecode only has no source to key on."""
    import py_compile

    (pkg / "compiled.py").write_text("x = 1\n")
    py_compile.compile(str(pkg / "compiled.py"), cfile=str(pkg / "compiled.pyc"))
    (pkg / "compiled.py").unlink()
    (pkg / "plugin.py").write_text("from mypkg import compiled\n")
    with pytest.raises(registry.CodeHashError, match="mypkg.compiled"):
        _hash()
