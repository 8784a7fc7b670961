"""``python -m flows.table``: the success table counts only runs with every stage real, and the ablation
table puts each run under the one stage that read the simulator's truth (the latest run of each wins)."""
import time

import mlflow

from flows import table

REAL = {"tracker.name": "icp", "mesh.name": "rgbd", "segmenter.name": "color", "evaluator.observe": "camera"}


def _log(uri, task, robot, rate, causes=None, demos=3, **params):
    mlflow.set_tracking_uri(uri)
    exp = mlflow.set_experiment("marionette")
    with mlflow.start_run(experiment_id=exp.experiment_id, tags={"robot": robot, "marionette.commit": "abc"}) as run:
        mlflow.log_params({"task": task, "eval.episodes": 10, **REAL, **params})
        mlflow.log_metrics({"success_rate": rate, "demos_kept": demos,
                            **{f"failures.{k}": v for k, v in (causes or {}).items()}})
    time.sleep(0.01)  # distinct start times: the latest run of a cell wins
    return run.info.run_id


def test_runs_are_tabulated_by_the_stage_they_swapped_for_its_oracle(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _log(uri, "insert", "panda", 0.1, {"grasp_failed": 9})
    real = _log(uri, "insert", "panda", 0.2, {"grasp_failed": 8})
    mesh = _log(uri, "insert", "panda", 0.9, {"slip": 1}, demos=1, **{"mesh.name": "sim"})
    _log(uri, "insert", "panda", 0.5, **{"evaluator.observe": "sim"})
    tracker = _log(uri, "insert", "panda", 0.3, **{"evaluator.observe": "sim", "tracker.name": "sim"})  # oracle=tracker
    _log(uri, "insert", "panda", 0.4, **{"evaluator.observe": "sim", "segmenter.name": "sim"})  # oracle=segmenter
    _log(uri, "insert", "panda", 1.0, **{"evaluator.observe": "sim", "mesh.name": "sim"})
    cells = table.collect(uri, "marionette", ["insert"], ["panda"])

    assert set(cells) == {("insert", "panda", s) for s in ("none", "tracker", "mesh", "segmenter", "observe",
                                                        "mesh+observe")}
    assert cells[("insert", "panda", "tracker")]["run"] == tracker
    assert table.real(cells) == {("insert", "panda"): cells[("insert", "panda", "none")]}
    assert cells[("insert", "panda", "none")]["run"] == real and cells[("insert", "panda", "none")]["ok"] == 2

    text = table.ablation_markdown(cells, ["insert"], ["panda"])
    assert "| insert | panda | 2/10 (3 demos) | 3/10 (3 demos) | 9/10 (1 demo) | 4/10 (3 demos) | 5/10 (3 demos) |" in text
    assert "- insert / panda / none: grasp_failed 8" in text and f"insert / panda / mesh: {mesh}" in text
    assert "mesh+observe" not in text  # two stages swapped at once is no ablation cell

    success = table.markdown(table.real(cells), ["insert"], ["panda"])
    assert "| panda | 2/10 | 2/10 |" in success and mesh not in success
    assert "demos kept by the filter (of the task's videos): insert 3" in success
