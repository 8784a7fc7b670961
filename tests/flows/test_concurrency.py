"""Two runs in one directory that need the same cache entry at once: one computes it, the other waits
for it and takes its artifact."""
import multiprocessing as mp
import time
from pathlib import Path

from flows.cache import _run_node
from flows.store import ArtifactStore


def _compute_slowly(log: str):
    def compute():
        with open(log, "a") as f:
            f.write("computed\n")
        time.sleep(1.0)
        return {"value": 42}, {"quality": 1.0}

    return compute


def _one_run(root: str, log: str, out: str) -> None:
    record = _run_node("depth", "k1", _compute_slowly(log), root)
    Path(out).write_text(repr(record["metrics"]) + ("shared" if record.get("shared") else ""))


def test_an_entry_two_processes_need_at_once_is_computed_once(tmp_path):
    root, log = str(tmp_path / "artifacts"), str(tmp_path / "log.txt")
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_one_run, args=(root, log, str(tmp_path / f"out{i}"))) for i in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(30)
        assert p.exitcode == 0
    assert Path(log).read_text().count("computed") == 1
    assert ArtifactStore(root).get("depth", "k1") == {"value": 42}
    shared = [(tmp_path / f"out{i}").read_text().endswith("shared") for i in range(2)]
    assert sorted(shared) == [False, True]
    # the run that waited reports the quality metrics the other measured (from the entry's record)
    assert all("'quality': 1.0" in (tmp_path / f"out{i}").read_text() for i in range(2))
    assert not list(Path(root).rglob("*.lock"))  # the locks are kept out of the artifacts


def _hold_lock(root: str, key: str, ready, release) -> None:
    from flows.store import entry_lock

    with entry_lock(Path(root), "depth", key):
        ready.set()
        release.wait(30)


def test_a_killed_writers_temporary_file_is_removed_but_not_a_live_writers(tmp_path):
    root = tmp_path / "artifacts"
    (root / "depth").mkdir(parents=True)
    dead, live = root / "depth" / ".k1.joblib.abc123.tmp", root / "depth" / ".k2.joblib.def456.tmp"
    dead.write_bytes(b"half"), live.write_bytes(b"half")
    ctx = mp.get_context("fork")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold_lock, args=(str(root), "k2", ready, release))
    holder.start()
    assert ready.wait(10)
    try:
        assert ArtifactStore(root).remove_orphans() == 1
        assert not dead.exists() and live.exists()
    finally:
        release.set()
        holder.join(10)
    assert ArtifactStore(root).remove_orphans() == 1 and not live.exists()
