"""A bad command line ends the run before any work with one line that names the input."""
import pytest

from tests.e2e.conftest import train as _train


@pytest.mark.parametrize("args, expect", [
    (["tracker=icpp"], "unknown tracker plugin 'icpp'"),
    (["task=plac"], "unknown task 'plac'"),
    (["policy.seed=="], "malformed override"),
    (["robot.description=robots/nowhere/arm.urdf"], "robot.description: file not found"),
    (["policy.horizon=abc"], "policy.horizon: expected an integer"),
    (["policy.train_steps=0"], "policy.train_steps"),
    (["eval.episodes=-3"], "eval.episodes: must be >= 1"),
    (["capture.n_scenes=1"], "capture.n_scenes"),
    (["task.prompt="], "prompt"),
    (["+task.succes.xy_tol=0.01"], "succes"),
    (["grasp.n_sampels=5"], "grasp.n_sampels: not an option of grasp plugin 'antipodal'; did you mean 'n_samples'?"),
])
def test_bad_command_lines_fail_with_one_line(plain_workdir, args, expect):
    root, env = plain_workdir
    out = _train(root, args, env)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and expect in lines[0], out.stderr
