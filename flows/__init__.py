"""Prefect flows of Marionette. Importing this package points Prefect's state (its database and
persisted results) under the working directory, so a fresh directory is a cold start."""
import os
from pathlib import Path

STATE_DIR = Path(os.environ.get("MARIONETTE_HOME", ".marionette")).absolute()

os.environ.setdefault("PREFECT_HOME", str(STATE_DIR / "prefect"))
os.environ.setdefault("PREFECT_LOCAL_STORAGE_PATH", str(STATE_DIR / "prefect" / "results"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "180")
os.environ.setdefault("PREFECT_LOGGING_LEVEL", "WARNING")
os.environ.setdefault("PREFECT_LOGGING_TO_API_ENABLED", "false")
os.environ.setdefault("MUJOCO_GL", "egl")
# Prefect creates its home without parents; a fresh working directory has none
Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)
