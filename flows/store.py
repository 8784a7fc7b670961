"""The artifact store: every node run's output as a file under ``root/<node>/<key>.joblib``, its record
beside it, and the per-entry locks that let two runs in one directory share it (``flows.cache`` keys
and runs the nodes on it)."""
from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
from pathlib import Path
from typing import Any

import joblib

from flows import faults
from registry.files import atomic_path

RECORD = ".record.json"  # beside an artifact: its node run's time, quality metrics and files' digests
ARTIFACT = ".joblib"
log = logging.getLogger("marionette")


def digest(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


class ArtifactStore:
    """Artifacts as files under ``root/<node>/<key>.joblib`` (compressed, written atomically), each with
    its record (``<key>.record.json``): the node run's metrics and the size and SHA-256 of its files, so a
    truncated or corrupt file is found before anything loads it, and recomputed."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self._intact: dict[tuple, bool] = {}  # (path, size, mtime) -> digest checked: each file hashed once

    def path(self, node: str, key: str, suffix: str = ARTIFACT) -> Path:
        return self.root / node / f"{key}{suffix}"

    def _files(self, node: str, key: str, side_file: str | None) -> dict[str, Path]:
        return {s: self.path(node, key, s) for s in (ARTIFACT, side_file) if s}

    def has(self, node: str, key: str, side_file: str | None = None) -> bool:
        """The entry is complete and intact: its artifact and the side file its node writes (a
        checkpoint) exist with the size and digest its record kept (an entry without digests, written
        before records kept them, is trusted)."""
        files = self._files(node, key, side_file)
        if not all(p.exists() for p in files.values()):
            return False
        kept = self.record(node, key).get("files")
        if kept is None:
            return True
        bad = [p.name for s, p in files.items() if not self._matches(p, kept.get(s))]
        if bad:
            log.warning("cache: %s entry %s is corrupt (%s: size or SHA-256 differs from its record); "
                        "computing it again", node, key, ", ".join(bad))
        return not bad

    def _matches(self, path: Path, kept: dict | None) -> bool:
        st = path.stat()
        if kept is None or st.st_size != kept["bytes"]:
            return False
        memo = (str(path), st.st_size, st.st_mtime_ns)
        if memo not in self._intact:
            self._intact[memo] = digest(path) == kept["sha256"]
        return self._intact[memo]

    def put(self, node: str, key: str, obj: Any, record: dict | None = None, side_file: str | None = None) -> Path:
        """The artifact, and its record written before it appears: the quality metrics a later run that
        finds the artifact without Prefect's record of it reports, and the size and digest of the
        artifact and of the side file the node wrote (``side_file``)."""
        final = self.path(node, key)
        with atomic_path(final) as tmp:
            joblib.dump(obj, tmp, compress=("zlib", 1))
            faults.reached("written", node, key)
            written = {ARTIFACT: Path(tmp), **({side_file: self.path(node, key, side_file)} if side_file else {})}
            files = {s: {"bytes": p.stat().st_size, "sha256": digest(p)} for s, p in written.items()}
            with atomic_path(self.path(node, key, RECORD)) as rec:
                Path(rec).write_text(json.dumps({**(record or {}), "files": files}))
        return final

    def record(self, node: str, key: str) -> dict:
        """The stored record of an entry ({"metrics": {}} if it has none, or it is unreadable)."""
        try:
            rec = json.loads(self.path(node, key, RECORD).read_text())
        except (OSError, ValueError):
            return {"metrics": {}}
        return rec if isinstance(rec, dict) else {"metrics": {}}

    def get(self, node: str, key: str) -> Any:
        return joblib.load(self.path(node, key))

    def remove_orphans(self) -> int:
        """Delete the temporary files of writes a killed process never finished (``atomic_path``'s
        ``.<key><suffix>.<random>.tmp``); a write in progress holds its entry's lock and is left alone."""
        removed = 0
        for tmp in self.root.glob("*/.*.tmp") if self.root.is_dir() else []:
            key = tmp.name[1:].split(".", 1)[0]
            with try_entry_lock(self.root, tmp.parent.name, key) as free:
                if free:
                    tmp.unlink(missing_ok=True)
                    removed += 1
        return removed


@contextlib.contextmanager
def entry_lock(root: Path, node: str, key: str):
    """An exclusive lock on one cache entry, across the processes of one machine (``fcntl``); the lock
    files live beside the artifacts (``locks/``), never among them."""
    from flows.env import file_lock

    with file_lock(_lock_path(root, node, key)):
        yield


@contextlib.contextmanager
def try_entry_lock(root: Path, node: str, key: str):
    """The entry's lock if no other process holds it: yields whether it was taken."""
    from flows.env import file_lock

    with file_lock(_lock_path(root, node, key), block=False) as taken:
        yield taken


def _lock_path(root: Path, node: str, key: str) -> Path:
    return root.parent / "locks" / f"{node}-{key}.lock"
