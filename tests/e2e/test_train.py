"""End to end on tiny settings, in a fresh directory: a cold run, an identical rerun (all cache hits),
a policy-only change, an out-of-tree plugin selected from the command line, and two runs at once in a
fresh directory (concurrency and determinism)."""
import os
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from flows.faults import SMALL, artifact_content
from tests.e2e.conftest import train as _train

# the fault harness's small config with three scenes of 33 frames, every demo kept (its 41-frame videos
# jump too far a frame for the filter in two of four), one episode, no video of it (15 s of rendering an
# evaluation) and a shorter training: what these tests check is the cache, the resume and the keys, not
# the policy or the filter, and each of their cold runs costs the test run more than a minute
TINY = [*SMALL, "capture.n_scenes=3", "video.n_frames=33", "filter=none", "eval.record_video=false",
        "eval.episodes=1", "policy.train_steps=50"]


def _extra_plugin(root: Path) -> Path:
    """A throwaway plugin package: a filter that rejects every other demonstration."""
    pkg = root / "marionette_extra"
    (pkg / "conf" / "filter").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "conf" / "__init__.py").write_text("")
    (pkg / "conf" / "filter" / "every_other.yaml").write_text("name: every_other\nkeep_first: true\n")
    (pkg / "filters.py").write_text(textwrap.dedent("""
        from registry.artifacts import FilterVerdict
        from registry.contracts import FilterPlugin

        from dataclasses import dataclass

        class EveryOther(FilterPlugin):
            @dataclass(frozen=True)
            class Options:
                keep_first: bool = True

            def judge(self, demos, tracks, prompts, task, meshes):
                keep = [(i % 2 == 0) == self.opts.keep_first for i in range(len(demos))]
                return FilterVerdict(keep, ["" if k else "every_other: odd scene" for k in keep])
    """))
    (root / "pyproject.toml").write_text(textwrap.dedent("""
        [build-system]
        requires = ["setuptools>=68"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "marionette-extra-test"
        version = "0.0.1"
        [project.entry-points."marionette.filter"]
        every_other = "marionette_extra.filters:EveryOther"
        [tool.setuptools.packages.find]
        include = ["marionette_extra*"]
        [tool.setuptools.package-data]
        marionette_extra = ["conf/**/*.yaml"]
    """))
    target = root / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(root)], check=True)
    return target


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    site = _extra_plugin(root / "extra")
    env = {**os.environ, "MUJOCO_GL": "egl", "MARIONETTE_HOME": str(root / ".marionette"),
           "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    return root, env


def _hits(out: str) -> tuple[int, int]:
    m = re.search(r"cache: (\d+)/(\d+) node runs were cache hits", out)
    assert m, out[-3000:]
    return int(m.group(1)), int(m.group(2))


def _table(out: str) -> dict[str, tuple[int, int]]:
    rows = {}
    for m in re.finditer(r"^\| (\w+) \| (\d+) \| (\d+)/\d+ \|", out, re.M):
        rows[m.group(1)] = (int(m.group(2)), int(m.group(3)))
    return rows


def _kill_after_videos(cwd: Path, env: dict, n: int = 2, timeout: float = 600) -> None:
    """Start a run and kill it once ``n`` videos are stored (a crash mid-way)."""
    proc = subprocess.Popen([sys.executable, "-m", "flows.train", *TINY], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    videos = Path(env["MARIONETTE_HOME"]) / "artifacts" / "video"
    t0 = time.time()
    while time.time() - t0 < timeout and proc.poll() is None:
        if videos.is_dir() and len(list(videos.glob("*.joblib"))) >= n:
            break
        time.sleep(0.2)
    proc.kill()
    proc.wait()


def test_killed_run_resumes_then_cached_rerun_then_policy_change(workdir):
    root, env = workdir
    _kill_after_videos(root, env)
    assert not list((root / ".marionette" / "artifacts").rglob("*.tmp")), "half-written entries left"
    cold = _train(root, TINY, env)
    assert cold.returncode == 0, cold.stderr[-4000:]
    assert re.search(r"success rate \(place, panda\): [0-9.]+ \(\d/1\)", cold.stdout)
    assert re.search(r"mlflow run id: [0-9a-f]{32}", cold.stdout)
    hits, runs = _hits(cold.stdout)
    assert runs > 10 and hits >= 3  # capture, prompts and the finished videos came from the cache
    assert _table(cold.stdout)["policy"] == (1, 0)
    assert (root / "mlflow.db").exists() and (root / ".marionette" / "artifacts").is_dir()

    again = _train(root, TINY, env)
    assert again.returncode == 0, again.stderr[-4000:]
    hits, runs = _hits(again.stdout)
    assert hits == runs, again.stdout[-3000:]

    reseed = _train(root, TINY + ["policy.seed=1"], env)
    assert reseed.returncode == 0, reseed.stderr[-4000:]
    table = _table(reseed.stdout)
    recomputed = {node for node, (n, h) in table.items() if h < n}
    assert recomputed == {"policy", "evaluator"}, table


def test_a_node_run_again_on_its_stored_inputs_gives_its_stored_metrics_and_writes_nothing(workdir):
    """``flows.rerun tracker``: scene 0's tracker with the run's own config measures what the run stored
    for it (the same inputs and code); with more noise (``--vs``) it measures worse; the cache is as it was."""
    import json

    root, env = workdir
    art = root / ".marionette" / "artifacts"
    before = sorted(art.rglob("*"))
    out = subprocess.run([sys.executable, "-m", "flows.rerun", "tracker", *TINY, "--scenes", "0",
                          "--vs", "tracker.noise_t=0.02"], cwd=root, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-4000:]
    head, _, row = [line for line in out.stdout.splitlines() if line.startswith("|")][:3]
    cells = dict(zip([c.strip() for c in head.split("|")[1:-1]], [c.strip() for c in row.split("|")[1:-1]]))
    stored = [json.loads(p.read_text())["metrics"] for p in (art / "tracker").glob("*.record.json")]
    now = float(cells["track_err_m (now)"])
    assert any(abs(m["track_err_m"] - now) <= 1e-3 * now for m in stored), (now, stored)
    assert float(cells["track_err_m (vs tracker.noise_t=0.02)"]) > 3 * now, cells
    assert sorted(art.rglob("*")) == before


def test_out_of_tree_plugin_selected_from_the_command_line(workdir):
    root, env = workdir
    # what is checked is the filter's verdict: the policy and the evaluation after it as short as they go
    args = TINY + ["filter=every_other", "hydra.searchpath=[pkg://marionette_extra.conf]", "policy.train_steps=20",
                   "policy.warmup_steps=5", "eval.episodes=1", "eval.record_video=false"]
    out = _train(root, args, env)
    assert out.returncode == 0, out.stderr[-4000:]
    assert "demos kept: 2/3" in out.stdout and "every_other: odd scene" in out.stdout


def test_two_runs_at_once_in_a_fresh_directory_finish_with_the_artifacts_of_the_killed_and_resumed_run(workdir):
    """Concurrency and determinism: two runs of one config started at once in one fresh directory both
    finish (they share its Prefect database, cache and MLflow store), and give the same key and the same
    contents for every node as the first directory's run (which was killed mid-way and resumed), the
    same checkpoint weights and so the same outcome for every episode."""
    import torch

    root, env = workdir
    fresh = root / "fresh"
    fresh.mkdir()
    # each run on its own temporary Prefect server (not the tests' standing one), as a user's two runs
    # with no API set: both create the directory's Prefect database, one under the other's lock
    env2 = {**{k: v for k, v in env.items() if k != "PREFECT_API_URL"}, "MARIONETTE_HOME": str(fresh / ".marionette")}
    procs = [subprocess.Popen([sys.executable, "-m", "flows.train", *TINY], cwd=fresh, env=env2,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=1200) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err[-4000:]
        assert re.search(r"success rate \(place, panda\): [0-9.]+ \(\d/1\)", out)
    first, second = root / ".marionette" / "artifacts", fresh / ".marionette" / "artifacts"
    entries = sorted(second.glob("*/*.joblib"))
    assert len({p.parent.name for p in entries}) >= 10
    for p in entries:
        twin = first / p.parent.name / p.name
        assert twin.exists(), f"{p.parent.name}: key {p.stem} not in the first directory (a key that depends on the path?)"
        assert artifact_content(p) == artifact_content(twin), f"{p.parent.name} differs"
    for pt in second.glob("trained/*.pt"):
        a, b = (torch.load(f, map_location="cpu", weights_only=True)["state_dict"]
                for f in (pt, first / "trained" / pt.name))
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), "checkpoint weights differ"


def test_an_episode_replayed_from_the_cache_is_the_run_s_episode(workdir):
    """``flows.episodes`` replays episode 0 of the cached TINY run: the same outcome as the run's
    evaluation, a video of it, the episode's own log (the grasp it took), and nothing of the DAG
    computed again."""
    root, env = workdir
    run = _train(root, TINY, env)
    assert run.returncode == 0, run.stderr[-4000:]
    won = int(re.search(r"success rate \(place, panda\): [0-9.]+ \((\d)/1\)", run.stdout).group(1))
    before = sorted((root / ".marionette" / "artifacts").rglob("*.joblib"))
    out = subprocess.run([sys.executable, "-m", "flows.episodes", *TINY, "--only", "0", "--videos", "replays"],
                         cwd=root, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-4000:]
    line = re.search(r"^episode 0: (success|failure: \w+) after (\d+) steps.*video (\S+\.mp4)$", out.stdout, re.M)
    assert line, out.stdout[-3000:]
    if int(line.group(2)):  # the policy stepped: the object was grasped, and the log says which grasp
        assert re.search(r"^  grasp \d+ of \d+: width 0\.\d+ m", out.stderr, re.M), out.stderr[-3000:]
    assert (line.group(1) == "success") == bool(won), (line.group(1), run.stdout[-2000:])
    assert (root / line.group(3)).stat().st_size > 1000
    assert sorted((root / ".marionette" / "artifacts").rglob("*.joblib")) == before


def test_episodes_rejects_an_index_past_the_run_s_episodes(workdir):
    root, env = workdir
    out = subprocess.run([sys.executable, "-m", "flows.episodes", *TINY, "--only", "3"],
                         cwd=root, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "eval.episodes=1" in out.stderr and "Traceback" not in out.stderr, out.stderr
