"""Where a run keeps its state, set before Prefect is imported (Prefect reads its settings then)."""
from __future__ import annotations

import os
from pathlib import Path


def state_dir() -> Path:
    return Path(os.environ.get("MARIONETTE_HOME", ".marionette")).absolute()


def configure() -> Path:
    """Prefect's database and persisted results under the state directory; quiet, no analytics; off-screen
    rendering for MuJoCo. Values already in the environment win."""
    home = state_dir()
    os.environ.setdefault("PREFECT_HOME", str(home / "prefect"))
    os.environ.setdefault("PREFECT_LOCAL_STORAGE_PATH", str(home / "prefect" / "results"))
    os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
    os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "180")
    # Prefect logs a failed task's traceback at ERROR; our own line names the input and the stage, and a
    # bug's traceback reaches the console anyway (the flow re-raises it)
    os.environ.setdefault("PREFECT_LOGGING_LEVEL", "CRITICAL")
    os.environ.setdefault("PREFECT_LOGGING_TO_API_ENABLED", "false")
    os.environ.setdefault("MUJOCO_GL", "egl")
    Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)  # Prefect makes no parents
    return home
