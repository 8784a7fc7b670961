"""Everything a run can check before any node computes: plugin names, every plugin's options, the fixed
steps' configs, the task (its schema) and the robot (its description). Each problem is one line naming
the key or file; ``flows.train`` prints it and exits with code 2."""
from __future__ import annotations

import logging
from dataclasses import dataclass

from omegaconf import DictConfig

import registry
from flows import runners, steps
from flows.dag import Node, kinds
from flows.jobs import Settings
from flows.preflight import CONF
from registry.options import ConfigError, InputError, check, parse, plain
from registry.sealed import TruthRead

# what a run reports as one line with exit code 2 (anything else is a bug, and keeps its traceback)
RUN_ERRORS = (InputError, registry.UnknownPlugin, registry.CodeHashError, FileNotFoundError, TruthRead)


@dataclass(frozen=True)
class RunConfig:
    state_dir: str = ".marionette"  # cache and artifacts; a fresh directory is a cold start
    workers: int = 2  # nodes run at once: threads (runner=local), the local Dask cluster's processes (runner=dask)
    interpolation_factor: int = 2  # 16 -> 32 fps
    check_truth: bool = False  # any plugin but the sim stand-ins that reads a truth field fails the run

    def __post_init__(self):
        check(self.workers >= 1, "workers", f"must be >= 1, got {self.workers}")
        check(self.interpolation_factor >= 1, "interpolation_factor", f"must be >= 1, got {self.interpolation_factor}")


STEP_CONFIGS = {"calibrate": steps.CalibrateConfig, "keyframes": steps.KeyframeConfig, "eval": steps.EvalConfig}


def before_work(cfg: DictConfig, dag: list[Node], settings: Settings) -> dict:
    """Raise one of ``RUN_ERRORS`` for the first problem; return the task, validated, defaults filled."""
    from plugins.sim.task import load_task

    for kind in kinds(dag):
        registry.check(kind, str(cfg[kind].name))
    parse(RunConfig, {k: plain(cfg[k]) for k in ("state_dir", "workers", "interpolation_factor", "check_truth")}, "train")
    runners.options(cfg).preflight()  # an option, or a cluster that does not answer
    for section, schema in STEP_CONFIGS.items():
        parse(schema, plain(cfg[section]), section)
    for kind in kinds(dag):
        settings.options(kind)
    for kind in kinds(dag):  # the files and weights each plugin will read, before any work
        settings.plugin(kind).preflight()
    task = load_task(plain(cfg.task), source=str(CONF / "task" / f"{cfg.task.name}.yaml"))
    # a robot whose description cannot be used fails here, not after the demos are made (built once:
    # the run uses this same instance)
    settings.plugin("robot")
    # plugins that work together: the evaluator checks the plugins it is handed (e.g. an online tracker)
    settings.plugin("evaluator").check_uses({k: settings.plugin(k) for k in ("segmenter", "tracker")})
    return task


def quiet_libraries() -> None:
    """Our own lines say what happened; Prefect's run records and HTTP chatter stay out of the console."""
    for name in ("prefect", "httpx", "httpcore", "alembic", "mlflow", "urllib3", "trimesh", "OpenGL", "distributed"):
        logging.getLogger(name).setLevel(logging.CRITICAL if name == "prefect" else logging.WARNING)
    # "Still processing items" while a failed run's events drain at exit
    logging.getLogger("EventsWorker").setLevel(logging.ERROR)
    # "only got N/M samples" from even surface sampling: the grasp plugin falls back on its own
    logging.getLogger("trimesh.sample").setLevel(logging.ERROR)


__all__ = ["RUN_ERRORS", "before_work", "quiet_libraries", "ConfigError"]
