"""MLflow logging: one run per ``flows.train`` job; the jobs of one Hydra multirun share a parent run."""
from __future__ import annotations

import json
from typing import Any

import mlflow
from mlflow.tracking import MlflowClient

SWEEP_TAG = "marionette.sweep"


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(d, (list, tuple)):
        out[prefix[:-1]] = json.dumps(d)
    else:
        out[prefix[:-1]] = d
    return out


CODE_PATHS = ("registry", "flows", "plugins", "conf", "pyproject.toml")  # what a run executes (not tests, docs)


def code_commit() -> str:
    """The last git commit that changed the code that ran (``-dirty`` with uncommitted changes to it), or
    ``unknown`` outside a checkout: a figure names the commit it was measured at, and a later commit of
    tests or docs alone does not make it stale."""
    import subprocess
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    try:
        head = subprocess.run(["git", "log", "-1", "--format=%h", "--abbrev=12", "--", *CODE_PATHS], cwd=repo,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all", "--", *CODE_PATHS],
                               cwd=repo, capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


# the libraries whose numbers reach the results (a rebuilt machine with other versions in pyproject's
# ranges kept other demos from the same code: a run says what it ran on)
VERSIONED = ("numpy", "scipy", "torch", "open3d-cpu", "opencv-python-headless", "mujoco", "pin", "trimesh",
             "scikit-image", "diffusers")


def library_versions() -> str:
    """``name==version`` of the libraries in ``VERSIONED`` that are installed, comma-separated."""
    from importlib import metadata

    found = []
    for name in VERSIONED:
        try:
            found.append(f"{name}=={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            continue
    return ", ".join(found)


def setup(tracking_uri: str, experiment: str) -> str:
    """Point MLflow at the store and create it now, in this (parent) process, before any workers; a
    SQLite store under a lock (two runs started at once would both create and migrate it)."""
    import contextlib
    from pathlib import Path

    from flows.env import file_lock

    mlflow.set_tracking_uri(tracking_uri)
    db = tracking_uri.removeprefix("sqlite:///") if tracking_uri.startswith("sqlite:///") else None
    with file_lock(Path(db + ".lock")) if db else contextlib.nullcontext():
        exp = mlflow.set_experiment(experiment)
    return exp.experiment_id


def parent_run(experiment_id: str, sweep_dir: str, name: str) -> str:
    """The parent run of a multirun sweep (found by its sweep directory, created by the first job)."""
    client = MlflowClient()
    found = client.search_runs([experiment_id], filter_string=f"tags.`{SWEEP_TAG}` = '{sweep_dir}'",
                               max_results=1)
    if found:
        return found[0].info.run_id
    run = client.create_run(experiment_id, run_name=name, tags={SWEEP_TAG: sweep_dir})
    client.set_terminated(run.info.run_id)
    return run.info.run_id


def sweep_run_name(sweep_dir: str) -> str:
    from pathlib import Path

    return f"sweep {Path(sweep_dir).name}"


def log_params(params: dict[str, Any]) -> None:
    items = {k: (str(v)[:500] if v is not None else "null") for k, v in params.items()}
    keys = sorted(items)
    for i in range(0, len(keys), 90):  # MLflow caps a batch at 100 params
        mlflow.log_params({k: items[k] for k in keys[i:i + 90]})
