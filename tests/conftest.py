"""One Prefect API server for the test session (one per xdist worker), which the runs the tests start
reach through ``PREFECT_API_URL``, as a user's runs reach a standing server (README, "Runners and
parallel sweeps"). Without it every ``flows.train`` a test starts brings up its own temporary server,
5-10 s each on an idle machine and a few dozen in the default run (793 s against 674 s with this, one
clone). The tests of that temporary server's start (two runs at once in one fresh directory) take
``PREFECT_API_URL`` out of their runs' environment.
An API already set in the environment is used as it is."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request

import pytest


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _healthy(url: str) -> bool:
    try:
        with urllib.request.urlopen(f"{url}/health", timeout=2) as r:
            return r.status == 200
    except OSError:
        return False


@pytest.fixture(scope="session", autouse=True)
def prefect_api(tmp_path_factory):
    if os.environ.get("PREFECT_API_URL"):
        yield os.environ["PREFECT_API_URL"]
        return
    home = tmp_path_factory.mktemp("prefect-api")
    port = _free_port()
    url = f"http://127.0.0.1:{port}/api"
    env = {**os.environ, "PREFECT_HOME": str(home), "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
           "PREFECT_SERVER_UI_ENABLED": "false"}
    log = open(home / "server.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "prefect", "server", "start", "--host", "127.0.0.1",
                             "--port", str(port), "--no-services", "--no-ui"],
                            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=home)
    t0 = time.time()
    while not _healthy(url):
        if proc.poll() is not None or time.time() - t0 > 180:
            proc.kill()
            log.close()
            raise RuntimeError(f"the tests' Prefect server did not start: {(home / 'server.log').read_text()[-2000:]}")
        time.sleep(0.3)
    os.environ["PREFECT_API_URL"] = url  # the runs the tests start inherit it
    try:
        yield url
    finally:
        os.environ.pop("PREFECT_API_URL", None)
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
