"""A toy DAG on the real machinery (Prefect, the artifact store), in a fresh state directory: a cold run
computes every node, a rerun none, a deleted side file (a checkpoint) reruns its node only, so do a
truncated side file and an artifact with one byte changed, and a per-scene node gets its own scene's
input while a gathering node gets the list; with every entry stored, the Refs come without Prefect."""
import json
import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent('''
    import json, sys
    from pathlib import Path
    from flows.env import configure
    configure()
    from prefect import flow
    from flows.cache import NodeLog
    from flows.store import ArtifactStore
    from flows.dag import Node, Pipeline, validate

    class Settings:
        def name(self, kind): return "none"
        def options(self, kind): return {}
        def plugin(self, kind): return None
        def step_config(self, section): return {"scale": 10}

    def make(config, scene):
        return scene * config["scale"]

    def write(filter, made, out_path):
        Path(out_path).write_text(str(sum(made)))
        return {"n": len(made)}

    def read(config, written):
        return Path(written["path"]).read_text()

    DAG = [Node("made", make, config="c", inputs=("scene",), per_scene=True),
           Node("written", write, kind="filter", inputs=("made",), side_file=".txt"),
           Node("read", read, config="c", inputs=("written",))]
    validate(DAG, {"scene"})
    log = NodeLog()
    store = ArtifactStore(Path(sys.argv[1]) / "artifacts")
    run = flow(name="toy")(lambda: Pipeline(DAG, store, Settings(), lambda s: {"scene": s},
                                            n_scenes=lambda refs: 3, log=log).run())
    quick = Pipeline(DAG, store, Settings(), lambda s: {"scene": s}, n_scenes=lambda refs: 3,
                     log=NodeLog()).stored()  # before the run: what it finds without Prefect
    refs = run()
    same = None if quick is None else (quick["read"].key == refs["read"].key and quick["read"].load() == refs["read"].load()
                                       and [r.key for r in quick["made"]] == [r.key for r in refs["made"]])
    print(json.dumps({"stored": same, "read": refs["read"].load(), "made": [r.load() for r in refs["made"]],
                      "hits": {r.node: r.hit for r in log.records if r.node != "made"},
                      "made_hits": sum(r.hit for r in log.records if r.node == "made"),
                      "side": str(store.path("written", refs["written"].key, ".txt")),
                      "made_files": [str(store.path("made", r.key)) for r in refs["made"]]}))
''')


def _run(tmp_path, state: str = "state"):
    env = {**os.environ, "MARIONETTE_HOME": str(tmp_path / state), "PREFECT_HOME": str(tmp_path / state / "p"),
           "PREFECT_LOCAL_STORAGE_PATH": str(tmp_path / state / "p" / "results")}
    script = tmp_path / "toy_dag.py"  # a file: calls are keyed by their source
    script.write_text(SCRIPT)
    out = subprocess.run([sys.executable, str(script), str(tmp_path / state)], capture_output=True, text=True,
                         env=env, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_toy_dag_caches_and_side_files_are_part_of_the_entry(tmp_path):
    cold = _run(tmp_path)
    assert cold["made"] == [0, 10, 20] and cold["read"] == "30"
    assert cold["made_hits"] == 0 and not any(cold["hits"].values()) and cold["stored"] is None
    again = _run(tmp_path)
    assert again["made_hits"] == 3 and all(again["hits"].values())
    assert again["stored"] is True  # all stored: the run's own Refs, without an orchestrator
    os.unlink(again["side"])  # the checkpoint is gone: its record must not be trusted
    third = _run(tmp_path)
    assert third["stored"] is None
    assert third["hits"] == {"filter": False, "read": True}  # the same key downstream: not recomputed
    assert third["read"] == "30" and third["made_hits"] == 3
    assert os.path.exists(third["side"])


def test_a_truncated_or_corrupt_file_in_the_cache_is_computed_again_not_loaded(tmp_path):
    cold = _run(tmp_path)
    with open(cold["side"], "r+b") as f:  # a checkpoint cut short (a full disk, a copy interrupted)
        f.truncate(1)
    blob = bytearray(open(cold["made_files"][1], "rb").read())
    blob[len(blob) // 2] ^= 0xFF  # one byte changed, the size kept
    open(cold["made_files"][1], "wb").write(bytes(blob))
    again = _run(tmp_path)
    assert again["made_hits"] == 2 and again["hits"] == {"filter": False, "read": True}
    assert again["made"] == [0, 10, 20] and again["read"] == "30"
    assert open(cold["side"]).read() == "30"
    third = _run(tmp_path)  # and what was written again is trusted again
    assert third["made_hits"] == 3 and all(third["hits"].values())


def test_a_state_directory_moved_elsewhere_is_all_cache_hits(tmp_path):
    cold = _run(tmp_path)
    (tmp_path / "state").rename(tmp_path / "moved")
    again = _run(tmp_path, "moved")
    assert again["made_hits"] == 3 and all(again["hits"].values())
    assert again["read"] == cold["read"] == "30" and again["side"].startswith(str(tmp_path / "moved"))
