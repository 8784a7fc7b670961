"""A Hydra multirun goes on past a job that fails on bad input: the job's one line is printed and kept in
its output folder (``error.txt``), the next job runs, and the sweep ends with exit code 2 and the list of
the jobs that failed (``FailedJobs``, a Hydra callback registered in ``conf/train.yaml``). Files, not
memory, so that a launcher running the jobs in other processes reports them too."""
from __future__ import annotations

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
