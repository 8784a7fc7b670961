"""What the end-to-end files share: a run of ``flows.train`` in a directory, and a fresh one per file."""
import os
import subprocess
import sys
from pathlib import Path

import pytest


def train(cwd: Path, args: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "flows.train", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def plain_workdir(tmp_path_factory):
    """A fresh directory and the environment of a run in it (its own state directory)."""
    root = tmp_path_factory.mktemp("e2e")
    return root, {**os.environ, "MUJOCO_GL": "egl", "MARIONETTE_HOME": str(root / ".marionette")}
