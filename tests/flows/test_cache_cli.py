"""``python -m flows.cache``: the cache listed by node, and gc removing what no MLflow run references
(nothing without --yes)."""
import os
import time

import mlflow

from flows import cache
from flows.report import NODE_KEYS


def _store(root):
    for node, key, suffixes in (("video", "aaa", (".joblib",)), ("video", "bbb", (".joblib",)),
                                ("trained", "ccc", (".joblib", ".pt")), ("trained", "ddd", (".joblib", ".pt"))):
        (root / node).mkdir(parents=True, exist_ok=True)
        for s in suffixes:
            (root / node / f"{key}{s}").write_bytes(b"x" * 1000)
    old = time.time() - 3 * 86400
    os.utime(root / "video" / "bbb.joblib", (old, old))


def test_gc_removes_only_what_no_run_references(tmp_path, capsys):
    root = tmp_path / "state" / "artifacts"
    _store(root)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    mlflow.set_tracking_uri(uri)
    with mlflow.start_run():
        mlflow.log_dict({"video": ["aaa"], "trained": ["ccc"]}, NODE_KEYS)
    with mlflow.start_run():  # a run from before runs recorded their keys
        pass
    args = ["--state-dir", str(tmp_path / "state"), "--tracking-uri", uri]

    assert cache.main(["list", *args]) == 0
    listing = capsys.readouterr().out
    assert "| video | 2 | 2.0 kB | 0.0 h | 3.0 d |" in listing and "| trained | 2 | 4.0 kB |" in listing

    assert cache.main(["gc", *args]) == 0  # a dry run: everything stays
    out = capsys.readouterr().out
    assert "2 MLflow runs" in out and "1 runs have no record" in out
    assert "dry run: 2 entries (3.0 kB) would be removed" in out
    assert len(list(root.glob("*/*"))) == 6

    assert cache.main(["gc", "--yes", *args]) == 0
    left = sorted(f.name for f in root.glob("*/*"))
    assert left == ["aaa.joblib", "ccc.joblib", "ccc.pt"], left
