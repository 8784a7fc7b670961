import subprocess
import sys

import numpy as np
import pytest

import registry
from registry import se3
from registry.contracts import KINDS


def test_every_kind_has_builtin_plugins_listed_without_import():
    code = ("import sys, registry; "
            "[registry.names(k) for k in registry.KINDS]; "
            "print(any(m.startswith('plugins.') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    for kind in KINDS:
        assert registry.names(kind), kind


def test_unknown_plugin_names_kind_choices_and_closest():
    with pytest.raises(registry.UnknownPlugin) as e:
        registry.check("filter", "trajectroy")
    msg = str(e.value)
    assert "\n" not in msg
    assert "filter" in msg and "trajectory" in msg and "did you mean 'trajectory'" in msg
    with pytest.raises(registry.UnknownPlugin):
        registry.names("trackerz")


def test_load_builds_plugin_with_options_and_identity_hashes_source():
    f = registry.load("filter", "trajectory", max_step_m=0.5)
    assert f.opts.max_step_m == 0.5 and f.options["max_step_m"] == 0.5
    ident = registry.identity("filter", "trajectory")
    assert ident["plugin"] == "trajectory" and len(ident["source"]) == 16


def test_se3_round_trips():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    T = se3.make(Rotation.random(random_state=1), rng.normal(size=3))
    assert np.allclose(se3.inv(T) @ T, np.eye(4))
    assert np.allclose(se3.from_pose7(se3.to_pose7(T)), T)
    mid = se3.interpolate(np.eye(4), T, 0.5)
    dt, dr = se3.distance(np.eye(4), mid)
    assert dt == pytest.approx(np.linalg.norm(T[:3, 3]) / 2)
    assert dr == pytest.approx(Rotation.from_matrix(T[:3, :3]).magnitude() / 2)
