"""Command-line checks made before Hydra composes anything: a misspelt option, at any depth, is one line
naming it and the closest real one."""
import pytest

from flows.preflight import UsageError, check_overrides, group_choices


@pytest.mark.parametrize("args, expect", [
    (["grasp.n_sampels=5"], "grasp.n_sampels: not an option of grasp plugin 'antipodal'; did you mean 'n_samples'?"),
    (["robot.ik.restart=3"], "robot.ik.restart: not an option of robot plugin 'urdf'; did you mean 'restarts'?"),
    (["robot=ur5", "robot.gripper.add.palmm=[1,2,3]"], "robot.gripper.add.palmm: not an option"),
    (["evaluator.max_step=3"], "evaluator.max_step: not an option of evaluator plugin 'sim'; did you mean 'max_steps'?"),
    (["tracker=sim", "tracker.noise=0.1"], "tracker.noise: not an option of tracker plugin 'sim'"),
])
def test_misspelt_option_is_one_line(args, expect):
    with pytest.raises(UsageError) as e:
        check_overrides(args)
    assert expect in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("args", [["robot.ik.restarts=3"], ["robot=ur5", "robot.home=[0,0,0,0,0,0]"],
                                  ["policy.horizon=3"], ["robot.gripper.spheres=[]"], ["task.prompt=x"]])
def test_real_options_pass(args):
    check_overrides(args)


@pytest.mark.parametrize("oracle", group_choices("oracle"))
def test_every_oracle_preset_passes_the_checks_made_before_work(oracle):
    """An ablation job must not stop on its own config: oracle=tracker once left the rollout's online
    tracking to the sim tracker, which cannot track online (caught here), and oracle=segmenter the
    rollout's frames to the sim segmenter, which needs a generated video's truth (not caught before
    work: the evaluate node failed 11 minutes in)."""
    from flows import checks
    from flows.export import compose
    from flows.jobs import Settings
    from flows.train import DAG

    cfg = compose([f"oracle={oracle}", "task=hang", "robot=ur5"])
    checks.before_work(cfg, DAG, Settings(cfg))
