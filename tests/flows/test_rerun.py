"""flows.rerun's command line: a bad one is one line naming what is wrong, before any work."""
import pytest

from flows import rerun


def test_an_unknown_node_is_named_with_the_dag_s_nodes():
    with pytest.raises(rerun.RerunError, match="no node 'trackr' in the DAG .*tracker"):
        rerun.rerun(["trackr", "task=place"])


def test_a_node_with_a_side_file_is_refused():
    with pytest.raises(rerun.RerunError, match="'trained' writes a file beside its artifact"):
        rerun.rerun(["trained", "task=place"])


def test_scenes_must_be_indices():
    with pytest.raises(rerun.RerunError, match="--scenes: comma-separated scene indices, got 'a,b'"):
        rerun.rerun(["tracker", "--scenes", "a,b", "task=place"])


def test_the_table_has_a_row_per_scene_and_their_mean():
    rows = [{"scene": 0, "now": {"err": 1.0, "seconds": 2.0}, "vs x=1": {"err": 3.0, "seconds": 1.0}},
            {"scene": 1, "now": {"err": 2.0, "seconds": 2.0}, "vs x=1": {"err": 5.0, "seconds": 1.0}}]
    lines = rerun.table(["now", "vs x=1"], rows).splitlines()
    assert lines[0] == "| scene | err (now) | err (vs x=1) | seconds (now) | seconds (vs x=1) |"
    assert lines[-1] == "| mean | 1.5 | 4 | 2 | 1 |"
