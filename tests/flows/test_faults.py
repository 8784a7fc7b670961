"""The fault hook kills a run where it is told to, and what it leaves is either finished or cleaned up
and computed again; the harness (``python -m flows.faults``) on a small config, as a slow test."""
import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from flows.store import ArtifactStore
from flows.faults import ENV, SMALL, Point, choose, differences, kill_and_resume

RUN_NODE = textwrap.dedent('''
    import json, sys, time
    from flows.cache import _run_node
    from flows.store import ArtifactStore
    root = sys.argv[1]
    removed = ArtifactStore(root).remove_orphans()
    def compute():
        time.sleep(float(sys.argv[2]))
        return {"value": 7}, {"quality": 0.5}
    rec = _run_node("depth", "k1", compute, root)
    print(json.dumps({"removed": removed, "shared": bool(rec.get("shared"))}))
''')


def _node(tmp_path, fault: str | None, sleep: float = 0.0):
    env = {k: v for k, v in os.environ.items() if k != ENV}
    if fault:
        env[ENV] = fault
    return subprocess.run([sys.executable, "-c", RUN_NODE, str(tmp_path / "artifacts"), str(sleep)], env=env,
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("fault, sleep, stored", [
    ("start:depth:k1:0", 0.0, False),
    ("during:depth::0.3", 5.0, False),  # any key of the node; dies 0.3 s into a 5 s computation
    ("written:depth:k1:0", 0.0, False),
    ("stored:depth:k1:0", 0.0, True),
])
def test_a_run_killed_at_a_point_resumes_to_the_same_entry(tmp_path, fault, sleep, stored):
    killed = _node(tmp_path, fault, sleep)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    store = ArtifactStore(tmp_path / "artifacts")
    assert store.has("depth", "k1") == stored
    tmp_left = list((tmp_path / "artifacts").rglob(".*.tmp"))
    assert bool(tmp_left) == fault.startswith("written")  # the artifact's temporary file, never renamed
    again = _node(tmp_path, None)
    assert again.returncode == 0, again.stderr
    out = json.loads(again.stdout)
    assert out == {"removed": len(tmp_left), "shared": stored}
    assert store.get("depth", "k1") == {"value": 7} and store.record("depth", "k1")["metrics"] == {"quality": 0.5}
    assert not list((tmp_path / "artifacts").rglob(".*.tmp"))


def test_a_point_not_meant_for_this_node_run_does_nothing(tmp_path):
    assert _node(tmp_path, "start:depth:other:0").returncode == 0
    assert _node(tmp_path / "b", "written:tracker::0").returncode == 0


def test_points_go_to_the_least_hit_kind_earliest_in_the_dag_first():
    import numpy as np
    from collections import Counter

    remaining = [("video", "a"), ("video", "b"), ("depth", "c"), ("tracker", "d")]
    order = ["video", "depth", "tracker"]
    rng = np.random.default_rng(0)
    assert choose(remaining, Counter(), order, {}, rng).node == "video"
    assert choose(remaining, Counter(video=1), order, {}, rng).node == "depth"
    p = choose(remaining, Counter(video=1, depth=1, tracker=0), order, {("tracker", "d"): 2.0}, rng)
    assert p.node == "tracker" and p.key == "d" and p.phase in ("start", "during", "written", "stored")
    assert 0.0 <= p.delay <= 2.0


def test_differences_finds_a_changed_entry_and_a_foreign_key(tmp_path):
    a, b = (ArtifactStore(tmp_path / d / "artifacts") for d in ("a", "b"))
    for s in (a, b):
        s.put("depth", "k1", {"v": 1, "seconds": 3.0}, {"seconds": 3.0})
    b.put("depth", "k1", {"v": 1, "seconds": 9.0}, {"seconds": 9.0})  # wall time aside: the same
    assert differences(tmp_path / "a", tmp_path / "b") == []
    b.put("tracker", "k2", {"v": 2})
    a.put("tracker", "k2", {"v": 3})
    b.put("mesh", "k3", {})
    assert differences(tmp_path / "a", tmp_path / "b") == [
        "mesh: entry k3 not in the reference (a key that differs)", "tracker: entry k2 has other contents"]


@pytest.mark.slow
def test_the_harness_kills_resumes_and_finds_the_reference_contents(tmp_path):
    out = kill_and_resume(tmp_path, SMALL, n_points=4, seed=1,
                          log=lambda s: None)
    points: list[Point] = out["points"]
    assert len(points) >= 4 and sum(p.outcome == "killed" for p in points) >= 3
    assert all(not r["problems"] for r in out["rounds"]), out["rounds"]
