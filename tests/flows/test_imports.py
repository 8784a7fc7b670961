"""Importing the flows changes nothing on disk or in the environment: state appears only when a run starts."""
import os
import subprocess
import sys


def test_importing_flows_creates_no_state(tmp_path):
    code = ("import os, flows, flows.train, flows.dag, flows.cache, flows.report, flows.bench, flows.table; "
            "print('PREFECT_HOME' in os.environ)")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_", "MARIONETTE_"))}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "False"
    assert list(tmp_path.iterdir()) == []
