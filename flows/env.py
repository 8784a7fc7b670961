"""Where a run keeps its state, set before Prefect is imported (Prefect reads its settings then)."""
from __future__ import annotations

import contextlib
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
    # torch's idle OpenMP threads spin briefly, then sleep (read when torch loads): with two training
    # threads beside another busy process a step took 10 s with the default spin; a short spin keeps
    # most of the idle machine's gain (a step 199 ms on 1 thread, 129 ms on 2; passive: 202 ms)
    os.environ.setdefault("GOMP_SPINCOUNT", "10000")
    one_blas_thread()
    Path(os.environ["PREFECT_HOME"]).mkdir(parents=True, exist_ok=True)  # Prefect makes no parents
    return home


def one_blas_thread() -> None:
    """numpy's BLAS on one thread, as Dask's workers run it: a least-squares fit (the calibration's) then
    sums in the same order in a thread here, in a worker process and on a machine with more cores, so its
    result is the same to the bit wherever it ran (with two threads, local and Dask runs differed in the
    last bits of the fit). numpy is loaded by now, so the environment alone would come too late."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


@contextlib.contextmanager
def file_lock(path: Path, block: bool = True):
    """An exclusive lock across the processes of one machine (``fcntl``), on ``path`` (a small file kept).
    With ``block=False`` it yields whether the lock was free (and so taken) instead of waiting."""
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | (0 if block else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def start_prefect_api() -> str:
    """The Prefect API's address: ``PREFECT_API_URL`` if set, else this process's ephemeral server,
    started now while holding a lock on the Prefect home: two runs started at once in one directory
    would otherwise both create and migrate its database, and one fails ("no such table"). A later
    start finds it migrated and waits only for the other's first seconds."""
    from prefect.client.orchestration import get_client
    from prefect.settings import PREFECT_API_URL

    if url := PREFECT_API_URL.value():
        return url
    with file_lock(Path(os.environ["PREFECT_HOME"]) / ".startup.lock"):
        with get_client(sync_client=True) as client:  # starts the server and waits until it answers
            client.api_healthcheck()
            return str(client.api_url).rstrip("/")
