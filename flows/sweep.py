"""A Hydra multirun goes on past a job that fails on bad input: the job's one line is printed and kept in
its output folder (``error.txt``), the next job runs, and the sweep ends with exit code 2 and the list of
the jobs that failed (``FailedJobs``, a Hydra callback registered in ``conf/train.yaml``). Files, not
memory, so that a launcher running the jobs in other processes reports them too.

``SweepState`` makes what the jobs share before the first one starts, so that jobs run at once in other
processes (``hydra/launcher=joblib``) do not race to make it: the MLflow store and the sweep's parent run,
and one Prefect API server for all of them (each job would otherwise start its own on the same database)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from hydra.experimental.callback import Callback

ERROR_FILE = "error.txt"


def in_multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.initialized() and str(HydraConfig.get().mode) == "RunMode.MULTIRUN"


def record_failure(message: str) -> None:
    """Print the job's one line, naming the job by its overrides, and keep it for the sweep's end."""
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    line = f"error: job {hc.job.num} ({' '.join(hc.overrides.task)}): {message}"
    print(line, file=sys.stderr)
    out = Path(hc.runtime.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / ERROR_FILE).write_text(line + "\n")


class FailedJobs(Callback):
    def on_multirun_end(self, config, **kwargs) -> None:
        failed = sorted(Path(str(config.hydra.sweep.dir)).glob(f"*/{ERROR_FILE}"))
        if failed:
            print(f"{len(failed)} job(s) of the sweep failed:", file=sys.stderr)
            for f in failed:
                print("  " + f.read_text().strip(), file=sys.stderr)
            sys.exit(2)


class SweepState(Callback):
    def on_multirun_start(self, config, **kwargs) -> None:
        from flows import tracking
        from flows.checks import quiet_libraries
        from flows.env import configure

        quiet_libraries()
        sweep_dir = str(config.hydra.sweep.dir)
        experiment = tracking.setup(config.mlflow.tracking_uri, config.mlflow.experiment)
        tracking.parent_run(experiment, sweep_dir, tracking.sweep_run_name(sweep_dir))
        configure()
        from flows.runners import prefect_api_url

        os.environ["PREFECT_API_URL"] = prefect_api_url()  # every job's, in this process or in another
