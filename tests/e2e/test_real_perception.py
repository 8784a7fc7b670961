"""End to end with the default stages (all real: icp, rgbd, the camera observer) and every truth record
sealed, on a tiny config in a fresh directory: no plugin but the sim stand-ins reads the truth, and the
run on Dask workers gives the local runner's artifacts."""
import re

import pytest

from flows.faults import artifact_content
from tests.e2e.conftest import train as _train


# the default stages with every truth record sealed (registry/sealed.py): a plugin other than the sim
# stand-ins (capture, video, depth) that reads the simulator's truth ends the run with exit code 2; the
# tiny run keeps every demo (filter=none: 2 scenes are too few for the consensus of final poses)
REAL = ["task=place", "robot=panda", "capture.n_scenes=2", "video.n_frames=25", "video.failure_rate=0.0",
        "eval.episodes=1", "evaluator.max_steps=5", "policy.train_steps=50", "policy.warmup_steps=10",
        "policy.batch_size=16", "filter=none", "check_truth=true",
        "eval.record_video=false"]


def test_the_real_perception_reads_no_truth(plain_workdir):
    root, env = plain_workdir
    out = _train(root, REAL, env)
    assert out.returncode == 0, out.stderr[-4000:]
    assert re.search(r"success rate \(place, panda\): [0-9.]+ \(\d/1\)", out.stdout)
    oracle = _train(root, REAL + ["oracle=observe"], env)  # the rollout reads the simulator's poses: caught
    assert oracle.returncode == 2 and "read the simulator's hidden record" in oracle.stderr, oracle.stderr[-2000:]
    assert "Traceback" not in oracle.stderr, oracle.stderr[-4000:]  # a node's bad input is one line, not Prefect's log


@pytest.mark.slow  # 150 s (run with -m slow); the Dask runner on a toy DAG stays in the default run (tests/flows/test_runners.py)
def test_the_real_perception_on_dask_workers_gives_the_local_runs_artifacts(plain_workdir):
    """Determinism across runners with every stage real: the small real-perception run on a local Dask
    cluster, in a fresh directory, has the keys and the contents of the local runner's run above."""
    root, env = plain_workdir
    fresh = root / "dask"
    fresh.mkdir()
    env2 = {**env, "MARIONETTE_HOME": str(fresh / ".marionette")}
    out = _train(fresh, REAL + ["runner=dask"], env2)
    assert out.returncode == 0, out.stderr[-4000:]
    first, second = root / ".marionette" / "artifacts", fresh / ".marionette" / "artifacts"
    entries = sorted(second.glob("*/*.joblib"))
    assert {"tracker", "mesh", "segmenter", "evaluate"} <= {p.parent.name for p in entries}
    for p in entries:
        twin = first / p.parent.name / p.name
        assert twin.exists(), f"{p.parent.name}: key {p.stem} not made by the local run"
        assert artifact_content(p) == artifact_content(twin), f"{p.parent.name} differs on dask"
