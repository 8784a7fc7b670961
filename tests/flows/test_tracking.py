"""What an MLflow run records about the code and the libraries it ran on."""
import numpy as np

from flows import tracking


def test_library_versions_name_what_is_installed_and_skip_what_is_not(monkeypatch):
    monkeypatch.setattr(tracking, "VERSIONED", ("numpy", "no-such-distribution-here", "scipy"))
    import scipy

    assert tracking.library_versions() == f"numpy=={np.__version__}, scipy=={scipy.__version__}"
