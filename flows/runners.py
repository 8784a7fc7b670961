"""Where the DAG's nodes run (the ``runner`` config group).

``runner=local`` (default): threads of this process, ``workers`` at once (Prefect's ThreadPoolTaskRunner).
``runner=processes``: ``workers`` spawned processes of this machine (Prefect's ProcessPoolTaskRunner), one
node at a time each: no GIL shared between nodes, nothing to install or start but the processes.
``runner=dask``: the worker processes of a Dask cluster (prefect-dask's DaskTaskRunner), one node at a
time each: a local cluster of ``runner.n_workers`` processes that the run starts and stops, or an existing
cluster at ``runner.address`` (its workers must see this run's state directory and Python environment).

A node run reaches a worker process as a ``flows.jobs.Job`` packed by ``ForWorkers``: running it there
first applies this run's environment (MuJoCo's GL backend, Prefect's and Marionette's settings) and
``flows.env.configure()``, before the job's own modules (plugins, MuJoCo) are imported. The workers report
to this run's Prefect API (``shared_api``), not to an ephemeral server each would start on the same
database.
"""
from __future__ import annotations

import contextlib
import os
import re
import socket
from dataclasses import dataclass
from typing import Any, Callable, Iterator

from registry.options import ConfigError, check, did_you_mean, parse, plain

ADDRESS = re.compile(r"(tcp|tls)://(?P<host>[^\s:/]+|\[[0-9a-fA-F:]+\]):(?P<port>\d{1,5})")
ENV_PREFIXES = ("PREFECT_", "MARIONETTE_", "MUJOCO_", "DASK_")  # what a worker process must share with the run


@dataclass(frozen=True)
class Local:
    """No options of its own: as many threads as the top-level ``workers``."""

    def task_runner(self, workers: int):
        from prefect.task_runners import ThreadPoolTaskRunner

        return ThreadPoolTaskRunner(max_workers=workers)

    def ship(self, job: Callable) -> Callable:
        return job  # a thread shares this process: the job (and its built plugins) as it is

    def session(self) -> contextlib.AbstractContextManager:
        from flows.env import start_prefect_api

        start_prefect_api()  # now, under a lock: two runs in one directory must not both set its database up
        return contextlib.nullcontext()

    def preflight(self) -> None:
        pass


@dataclass(frozen=True)
class Dask:
    n_workers: int = 2  # worker processes of the local cluster (conf: the top-level ``workers``)
    address: str | None = None  # tcp://host:port of an existing Dask scheduler; then n_workers is unused

    def __post_init__(self):
        check(self.n_workers >= 1, "n_workers", f"must be >= 1, got {self.n_workers}")
        if self.address is not None:
            m = ADDRESS.fullmatch(self.address)
            check(m is not None and 0 < int(m["port"]) < 65536, "address",
                  f"expected tcp://host:port (a Dask scheduler), got '{self.address}'")

    def task_runner(self, workers: int):
        import logging

        # Dask's own INFO lines (workers starting and stopping) stay out of the console, here and in the
        # worker processes (they read it from the environment when they start)
        os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")
        logging.getLogger("distributed").setLevel(logging.WARNING)
        from prefect_dask import DaskTaskRunner

        if self.address:
            return DaskTaskRunner(address=self.address)
        # one thread per process: a worker builds the run's plugins once and runs one node at a time with
        # them (Dask gives its workers single-threaded BLAS too: n_workers nodes on n_workers cores); the
        # scheduler's web page on a free port, so that two runs on one machine do not compete for 8787
        return DaskTaskRunner(cluster_kwargs={"n_workers": self.n_workers, "threads_per_worker": 1,
                                              "processes": True, "dashboard_address": ":0"})

    def ship(self, job: Callable) -> Callable:
        return ForWorkers(job, worker_env())

    def session(self) -> contextlib.AbstractContextManager:
        return shared_api()

    def preflight(self) -> None:
        """An existing cluster must answer now, not after the run has set everything up."""
        if not self.address:
            return
        m = ADDRESS.fullmatch(self.address)
        try:
            socket.create_connection((m["host"].strip("[]"), int(m["port"])), timeout=5).close()
        except OSError as e:
            raise ConfigError(f"runner.address: no Dask scheduler answers at {self.address} "
                              f"({e.strerror or type(e).__name__})") from None


@dataclass(frozen=True)
class Processes:
    """No options of its own: as many processes as the top-level ``workers``."""

    def task_runner(self, workers: int):
        return process_pool(workers)

    def ship(self, job: Callable) -> Callable:
        return InPoolWorker(job, worker_env())

    def session(self) -> contextlib.AbstractContextManager:
        return shared_api()

    def preflight(self) -> None:
        pass


RUNNERS = {"local": Local, "processes": Processes, "dask": Dask}


def options(cfg) -> Local | Processes | Dask:
    """The ``runner`` section parsed: one ConfigError line naming the bad key."""
    section = dict(plain(cfg.get("runner")) or {"name": "local"})
    name = section.pop("name", None)
    if name not in RUNNERS:
        raise ConfigError(f"runner: unknown runner '{name}'; available: {', '.join(RUNNERS)}"
                          f"{did_you_mean(name, RUNNERS)}")
    return parse(RUNNERS[name], section, "runner")


# -- into a worker process --------------------------------------------------------------------------
def worker_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith(ENV_PREFIXES)}


class ForWorkers:
    """A job bound for another process: its pickle, opaque, and the run's environment. Run there, it sets
    the environment up and only then unpickles (and so imports) the job. Opaque bytes, because Dask may
    copy a task's arguments where they are submitted: a job that did the set-up as it was unpickled could
    do it in this process and reach the worker as a plain job."""

    def __init__(self, job: Callable, env: dict[str, str]):
        import cloudpickle  # functions of ``__main__`` (a test's script) travel by value

        self.env, self.payload = env, cloudpickle.dumps(job)

    def __call__(self) -> Any:
        import cloudpickle

        from flows.env import configure

        for k, v in self.env.items():  # the worker's own values win, as in ``configure``
            os.environ.setdefault(k, v)
        configure()
        from flows.checks import quiet_libraries

        quiet_libraries()  # the library chatter the run keeps out of the console, in the worker too
        return cloudpickle.loads(self.payload)()


class InPoolWorker(ForWorkers):
    """A job for a process of ``process_pool``: after it, the episode processes it may have started
    (the evaluator's loky pool, which idles 300 s before it exits) are stopped. The pool's worker joins
    its children when it exits, so otherwise the run waited minutes at its end for the pool's shutdown."""

    def __call__(self) -> Any:
        try:
            return super().__call__()
        finally:
            stop_loky()


def stop_loky() -> None:
    """Stop joblib's reusable loky executor of this process, if one was started (the next ``Parallel``
    starts another)."""
    import sys

    module = sys.modules.get("joblib.externals.loky.reusable_executor")
    executor = getattr(module, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=True)


def process_pool(workers: int):
    """Prefect's ProcessPoolTaskRunner with ``workers`` spawned processes, each of which exits when this
    process dies (a run killed with SIGKILL would otherwise leave them computing their node, then idling).

    Prefect waits for a task's upstream futures in a thread of a pool as small as the process pool, one
    thread blocked per waiting task: with two, the nodes waiting on others held both threads while
    nodes that were ready queued behind them. Here that pool is as wide as a DAG's node runs."""
    from concurrent.futures import ThreadPoolExecutor

    from prefect.task_runners import ProcessPoolTaskRunner

    class WideResolver(ProcessPoolTaskRunner):
        def __enter__(self):
            super().__enter__()
            self._resolver_executor.shutdown(wait=False)
            self._resolver_executor = ThreadPoolExecutor(max_workers=RESOLVER_THREADS,
                                                         thread_name_prefix="marionette-resolve")
            return self

    return WideResolver(max_workers=workers, initializer=exit_with_parent, initargs=(os.getpid(),))


RESOLVER_THREADS = 512  # more than a DAG's node runs (98 on the default config): none waits for a thread


def exit_with_parent(parent: int, every_s: float = 0.5) -> None:
    """A pool worker's initializer: a thread that ends this process (and its children) once ``parent``
    is gone (this process re-parented)."""
    import threading

    def watch():
        import time

        while os.getppid() == parent:
            time.sleep(every_s)
        _kill_children()
        os._exit(1)

    threading.Thread(target=watch, name="marionette-exit-with-parent", daemon=True).start()


def _kill_children() -> None:
    import psutil

    for child in psutil.Process().children(recursive=True):
        with contextlib.suppress(psutil.Error):
            child.kill()


@contextlib.contextmanager
def shared_api() -> Iterator[str]:
    """The Prefect API for this run and the processes it starts: ``PREFECT_API_URL`` if set, else this
    process's ephemeral server (started now). It is put in the environment (for worker processes started
    from here on) and in the settings every task carries to its worker."""
    from prefect.settings import PREFECT_API_URL, temporary_settings

    url = prefect_api_url()
    before = os.environ.get("PREFECT_API_URL")
    os.environ["PREFECT_API_URL"] = url
    try:
        with temporary_settings(updates={PREFECT_API_URL: url}):
            yield url
    finally:
        if before is None:
            os.environ.pop("PREFECT_API_URL", None)
        else:
            os.environ["PREFECT_API_URL"] = before


def prefect_api_url() -> str:
    """``PREFECT_API_URL`` if set, else the address of this process's ephemeral server (started now,
    under the Prefect home's lock: ``flows.env.start_prefect_api``)."""
    from flows.env import start_prefect_api

    return start_prefect_api()
