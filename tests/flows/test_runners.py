"""The runner group: a toy DAG on runner=dask (a local cluster of 2 worker processes) gives the same keys
and artifacts as on the local runner, its nodes running in those processes; a job run in another process
sets the run's environment up before it unpickles the job; bad runner options fail before any work with
one line naming them."""
import json
import os
import pickle
import subprocess
import sys
import textwrap

import pytest
from omegaconf import OmegaConf

from flows import runners
from flows.preflight import CONF, UsageError, check_overrides
from registry.options import ConfigError

SCRIPT = textwrap.dedent('''
    import json, os, sys
    from pathlib import Path
    from omegaconf import OmegaConf
    from prefect import flow
    from flows import runners
    from flows.cache import NodeLog
    from flows.store import ArtifactStore
    from flows.dag import Node, Pipeline, validate
    from flows.jobs import Settings

    def make(config, scene):
        if config.get("loky"):  # as the evaluator runs its episodes: a loky pool in the node's process
            from joblib import Parallel, delayed
            Parallel(n_jobs=2, backend="loky")(delayed(abs)(-i) for i in range(4))
        if config.get("sleep") and scene:  # scene 0 at once, the others busy
            import time
            time.sleep(config["sleep"])
        return {"scene": scene, "value": scene * config["scale"], "gl": os.environ.get("MUJOCO_GL")}

    def gather(config, made):
        return sum(m["value"] for m in made)

    def pid(out, args):  # as a quality metric: which process ran the node
        return {"pid": os.getpid()}

    DAG = [Node("made", make, config="toy", inputs=("scene",), per_scene=True),
           Node("total", gather, config="toy", inputs=("made",))]
    validate(DAG, {"scene"})

    if __name__ == "__main__":  # not again in the worker processes, which import this file
        from flows.env import configure
        from flows.faults import RUN_PID
        configure()
        os.environ[RUN_PID] = str(os.getpid())
        toy = {"scale": 10, **(json.loads(sys.argv[3]) if len(sys.argv) > 3 else {})}
        cfg = OmegaConf.create({"toy": toy, "runner": json.loads(sys.argv[2])})
        runner = runners.options(cfg)
        log = NodeLog()
        store = ArtifactStore(Path(sys.argv[1]) / "artifacts")
        pipeline = Pipeline(DAG, store, Settings(cfg), lambda s: {"scene": s}, n_scenes=lambda refs: 4,
                            measure=lambda node: pid, log=log, ship=runner.ship).prepare()
        with runner.session():
            refs = flow(name="toy", task_runner=runner.task_runner(2))(lambda: pipeline.run())()
        print(json.dumps({"made": [r.load() for r in refs["made"]], "total": refs["total"].load(),
                          "keys": {n: [r.key for r in (v if isinstance(v, list) else [v])] for n, v in refs.items()},
                          "pids": sorted({int(r.metrics["pid"]) for r in log.records}), "parent": os.getpid(),
                          "hits": sum(r.hit for r in log.records)}))
''')


def _env(state):
    # the script imports Prefect before ``configure``: the settings it would set, set here (a busy
    # machine takes over Prefect's default 20 s to start its server)
    (state / "p").mkdir(parents=True, exist_ok=True)
    return {**os.environ, "MARIONETTE_HOME": str(state), "PREFECT_HOME": str(state / "p"),
            "PREFECT_LOCAL_STORAGE_PATH": str(state / "p" / "results"), "MUJOCO_GL": "egl",
            "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "180", "PREFECT_SERVER_ANALYTICS_ENABLED": "false"}


def _command(tmp_path, state, runner, toy=None):
    script = tmp_path / "toy_runner.py"  # a file: calls are keyed by their source
    script.write_text(SCRIPT)
    return [sys.executable, str(script), str(state), json.dumps(runner), json.dumps(toy or {})]


def _run(tmp_path, name, runner, toy=None):
    state = tmp_path / name
    out = subprocess.run(_command(tmp_path, state, runner, toy), capture_output=True, text=True, env=_env(state),
                         timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_dask_runner_gives_the_local_runners_artifacts_from_worker_processes(tmp_path):
    local = _run(tmp_path, "local", {"name": "local"})
    dask = _run(tmp_path, "dask", {"name": "dask", "n_workers": 2})
    assert dask["made"] == local["made"] and dask["total"] == local["total"] == 60
    assert dask["keys"] == local["keys"]
    assert local["pids"] == [local["parent"]]
    assert dask["parent"] not in dask["pids"] and len(dask["pids"]) == 2  # both worker processes took nodes
    assert {m["gl"] for m in dask["made"]} == {"egl"}
    assert dask["hits"] == 0
    again = _run(tmp_path, "dask", {"name": "dask", "n_workers": 2})  # the cache answers in the workers too
    assert again["hits"] == 5 and again["made"] == dask["made"]


def test_process_runner_gives_the_local_runners_artifacts_from_worker_processes(tmp_path):
    local = _run(tmp_path, "local", {"name": "local"})
    procs = _run(tmp_path, "procs", {"name": "processes"})
    assert procs["made"] == local["made"] and procs["total"] == local["total"] == 60
    assert procs["keys"] == local["keys"]
    assert procs["parent"] not in procs["pids"] and len(procs["pids"]) == 2
    assert {m["gl"] for m in procs["made"]} == {"egl"} and procs["hits"] == 0
    again = _run(tmp_path, "procs", {"name": "processes"})
    assert again["hits"] == 5 and again["made"] == procs["made"]


def test_process_runner_ends_when_its_nodes_ran_loky_pools(tmp_path):
    """The evaluator runs its episodes in a loky pool, whose processes idle 300 s before they exit; a pool
    worker joins its children as it exits, and the run's end waits for the pool workers: the run must not
    wait for those 300 s."""
    import time

    t0 = time.perf_counter()
    out = _run(tmp_path, "loky", {"name": "processes"}, {"loky": True})
    assert out["total"] == 60 and len(out["pids"]) == 2
    assert time.perf_counter() - t0 < 120


def _workers_of(state) -> list:
    """The live pool worker processes (and their loky children) of the run in ``state``."""
    import psutil

    found = []
    for p in psutil.process_iter():
        try:
            if (p.status() != psutil.STATUS_ZOMBIE and p.environ().get("MARIONETTE_HOME") == str(state)
                    and "uvicorn" not in " ".join(p.cmdline())):
                found.append(p)  # not Prefect's server, which outlives a killed run and the next one reuses
        except psutil.Error:
            pass
    return found


def test_a_fault_in_a_process_runners_worker_kills_the_run_and_every_worker(tmp_path):
    """The fault harness's SIGKILL, reached in a worker process, kills the run's own process; the other
    worker, busy with a node, exits too rather than finishing it and idling."""
    import time

    state = tmp_path / "killed"
    env = {**_env(state), "MARIONETTE_FAULT": "stored:made:"}  # scene 0's, the other worker in scene 1's
    with open(tmp_path / "stderr", "w") as err:  # not a pipe: a worker left behind would hold it open
        proc = subprocess.run(_command(tmp_path, state, {"name": "processes"}, {"sleep": 300}), env=env,
                              stdout=subprocess.DEVNULL, stderr=err, timeout=300, cwd=tmp_path)
    assert proc.returncode == -9, (tmp_path / "stderr").read_text()[-3000:]
    deadline = time.monotonic() + 30
    while (left := _workers_of(state)) and time.monotonic() < deadline:
        time.sleep(0.5)
    names = [" ".join(p.cmdline())[:100] for p in left]
    for p in left:
        p.kill()
    assert not left, names


def test_a_job_run_elsewhere_sets_the_environment_up_before_it_is_unpickled(tmp_path):
    """The job's module reads the environment at import (as MuJoCo reads MUJOCO_GL)."""
    (tmp_path / "reads_env.py").write_text("import os\nSEEN = os.environ.get('MARIONETTE_TEST_FLAG')\n"
                                           "def job():\n    return SEEN\n")
    code = textwrap.dedent(f'''
        import pickle, sys
        sys.path.insert(0, {str(tmp_path)!r})
        import reads_env
        from flows.runners import ForWorkers
        sys.stdout.buffer.write(pickle.dumps(ForWorkers(reads_env.job, {{"MARIONETTE_TEST_FLAG": "set"}})))
    ''')
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_", "MARIONETTE_"))}
    packed = subprocess.run([sys.executable, "-c", code], capture_output=True, env=env, check=True).stdout
    code = (f"import os, pickle, sys\nsys.path.insert(0, {str(tmp_path)!r})\n"
            "job = pickle.loads(sys.stdin.buffer.read())\n"
            "assert 'reads_env' not in sys.modules and 'MARIONETTE_TEST_FLAG' not in os.environ\n"
            "print(job(), os.environ['PREFECT_HOME'])")
    out = subprocess.run([sys.executable, "-c", code], input=packed, capture_output=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr.decode()[-2000:]
    seen, prefect_home = out.stdout.decode().split()
    assert seen == "set" and prefect_home.startswith(str(tmp_path))  # and flows.env.configure() ran there


def _cfg(runner: str, *overrides: str):
    defaults = OmegaConf.load(CONF / "runner" / f"{runner}.yaml")
    cfg = OmegaConf.create({"workers": 2, "runner": defaults})
    cfg.merge_with_dotlist(list(overrides))
    return cfg


@pytest.mark.parametrize("runner, overrides, expect", [
    ("dask", ["runner.n_workers=0"], "runner.n_workers: must be >= 1, got 0"),
    ("dask", ["workers=0"], "runner.n_workers: must be >= 1, got 0"),
    ("dask", ["runner.address=localhost"],
     "runner.address: expected tcp://host:port (a Dask scheduler), got 'localhost'"),
    ("dask", ["runner.address=tcp://127.0.0.1:99999"], "runner.address: expected tcp://host:port"),
    ("dask", ["runner.n_workers=two"], "runner.n_workers: expected an integer, got 'two'"),
    ("dask", ["runner.threads=2"], "runner.threads: not an option; did you mean"),
    ("local", ["runner.n_workers=2"], "runner.n_workers: not an option (options: none)"),
    ("local", ["runner.name=dsak"], "runner: unknown runner 'dsak'; available: local, processes, dask; did you mean 'dask'?"),
])
def test_bad_runner_option_is_one_line_naming_it(runner, overrides, expect):
    with pytest.raises(ConfigError) as e:
        runners.options(_cfg(runner, *overrides))
    assert expect in str(e.value) and "\n" not in str(e.value)


def test_runner_defaults_and_a_cluster_that_does_not_answer():
    assert runners.options(_cfg("local")) == runners.Local()
    assert runners.options(_cfg("dask")) == runners.Dask(n_workers=2)
    assert runners.options(_cfg("processes")) == runners.Processes()
    assert runners.options(_cfg("dask", "workers=3")).n_workers == 3  # the top-level workers, unless set
    import socket

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    opts = runners.options(_cfg("dask", f"runner.address=tcp://127.0.0.1:{port}"))
    with pytest.raises(ConfigError, match=rf"runner.address: no Dask scheduler answers at tcp://127.0.0.1:{port}"):
        opts.preflight()


@pytest.mark.parametrize("args, expect", [
    (["runner=dsk"], "unknown runner 'dsk'; available: dask, local, processes; did you mean 'dask'?"),
    (["runner=dask", "runner.adress=tcp://h:1"],
     "runner.adress: not an option of runner 'dask'; did you mean 'address'?"),
    (["runner.n_workers=2"], "runner.n_workers: not an option of runner 'local'"),
])
def test_runner_typos_on_the_command_line_are_one_line(args, expect):
    with pytest.raises(UsageError) as e:
        check_overrides(args)
    assert expect in str(e.value) and "\n" not in str(e.value)
    check_overrides(["runner=dask", "runner.n_workers=3", "workers=1"])


def test_a_pickled_ref_carries_no_loaded_artifact():
    from flows.dag import Node
    from flows.jobs import Ref

    ref = Ref(Node("x", len), "k", store=None, keep=True)
    ref._obj = list(range(1000))
    assert pickle.loads(pickle.dumps(ref))._obj is None and ref._obj is not None


@pytest.mark.slow
def test_an_existing_cluster_whose_workers_lack_the_runs_environment(tmp_path):
    """``runner.address``: a scheduler and two workers started apart from the run, without its environment
    (no MUJOCO_GL, no Prefect or Marionette settings): the jobs set it up in them before they run."""
    import time

    bare = {k: v for k, v in os.environ.items() if not k.startswith(("PREFECT_", "MARIONETTE_", "MUJOCO_"))}
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([*dask, "--scheduler-file", str(file), "--port", "0", "--no-dashboard"], env=bare,
                              cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(600):
            if file.exists() and file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(file.read_text())["address"]
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nworkers",
                                       "2", "--nthreads", "1", "--no-dashboard"], env=bare, cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        local = _run(tmp_path, "local", {"name": "local"})
        remote = _run(tmp_path, "remote", {"name": "dask", "address": address})
    finally:
        for p in procs[::-1]:
            p.terminate()
            p.wait(timeout=60)
    assert remote["made"] == local["made"] and remote["keys"] == local["keys"]
    assert {m["gl"] for m in remote["made"]} == {"egl"} and remote["parent"] not in remote["pids"]
