"""SPOT end to end on synthetic relative demonstrations: train, save, load, closed-loop rollout."""
import inspect
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import registry
from plugins.policy.spot import SpotPolicy, SpotRunner
from registry.contracts import PolicyPlugin, PolicyRunner
from tests.policy.rollout import goal_error, rollout
from tests.policy.synth import GOAL, make_demos, start_pose

CONF = Path(__file__).resolve().parents[2] / "conf" / "policy" / "spot.yaml"

# small network and a short run: trains in well under a minute on 2 cores
TINY = dict(
    encoder_dims=[64, 64], down_dims=[32, 64, 128], diffusion_step_embed_dim=32, batch_size=64,
    train_steps=600, warmup_steps=50, lr=1e-3, progress_bar=False,
)


@pytest.fixture(scope="module")
def demos():
    return make_demos(12, seed=0)


@pytest.fixture(scope="module")
def trained(demos, tmp_path_factory):
    path = tmp_path_factory.mktemp("spot") / "policy.pt"
    policy = SpotPolicy(**TINY)
    metrics = policy.train(demos, str(path))
    return policy, path, metrics


def new_starts(n, seed=1234):
    rng = np.random.default_rng(seed)
    return [start_pose(rng) for _ in range(n)]


def conf_options() -> dict:
    """The YAML's options: every key but ``name`` (the flat ``conf/<kind>/<name>.yaml`` layout)."""
    conf = yaml.safe_load(CONF.read_text())
    assert conf["name"] == "spot"
    return {k: v for k, v in conf.items() if k != "name"}


def test_config_matches_constructor():
    conf = {"options": conf_options()}
    params = inspect.signature(SpotPolicy.__init__).parameters
    names = [n for n in params if n != "self"]
    assert sorted(conf["options"]) == sorted(names)
    for n in names:  # the YAML states the constructor's defaults
        default = params[n].default
        default = list(default) if isinstance(default, tuple) else default
        assert conf["options"][n] == default, n
    plugin = registry.load("policy", "spot", **conf["options"])
    assert isinstance(plugin, SpotPolicy) and isinstance(plugin, PolicyPlugin)
    with pytest.raises(TypeError):
        SpotPolicy(no_such_option=1)


def test_training_metrics_and_checkpoint(trained, demos):
    _, path, m = trained
    assert path.is_file()
    assert not [p for p in os.listdir(path.parent) if p.startswith(".tmp")]  # written atomically
    assert m["n_samples"] == sum(len(d.keyframes) for d in demos)
    assert m["train_seconds"] > 0 and np.isfinite(m["final_loss"])
    steps = [s for s, _ in m["loss_curve"]]
    assert steps[0] == 50 and steps[-1] == TINY["train_steps"]
    assert m["loss_curve"][-1][1] < 0.5 * m["loss_curve"][0][1]
    ckpt = torch.load(path, weights_only=True)
    assert set(ckpt) >= {"config", "normalizer", "state_dict"}
    assert ckpt["config"]["down_dims"] == TINY["down_dims"]


def test_load_and_predict(trained, demos):
    policy, path, _ = trained
    runner = policy.load(str(path))
    assert isinstance(runner, SpotRunner) and isinstance(runner, PolicyRunner)
    T0 = demos[0].T_target_grasp[0]
    poses, progress = runner.predict(T0)
    assert poses.shape == (4, 4, 4) and isinstance(progress, float) and 0.0 <= progress <= 1.0
    R = poses[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.tile(np.eye(3), (4, 1, 1)), atol=1e-9)
    np.testing.assert_allclose(poses[:, 3], np.tile([0, 0, 0, 1.0], (4, 1)))
    p7, _ = runner.predict_pose7(T0)
    np.testing.assert_allclose(np.linalg.norm(p7[:, 3:], axis=1), 1.0, atol=1e-9)
    # a fresh runner replays the same noise: same predictions
    again = SpotPolicy().load(str(path))  # the checkpoint's config wins over the loader's options
    np.testing.assert_allclose(again.predict(T0)[0], poses)
    runner.reset()
    np.testing.assert_allclose(runner.predict(T0)[0], poses)


def test_first_prediction_follows_the_demo(trained, demos):
    _, path, _ = trained
    runner = SpotRunner.from_checkpoint(str(path))
    d = demos[3]
    kf = d.T_target_grasp[d.keyframes]
    poses, progress = runner.predict(kf[0])
    assert np.linalg.norm(poses[0, :3, 3] - kf[1, :3, 3]) < 0.03
    assert progress < 0.3


def test_closed_loop_rollout_reaches_goal(trained):
    _, path, _ = trained
    runner = SpotRunner.from_checkpoint(str(path))
    for T0 in new_starts(3):
        T, progress, steps, _ = rollout(runner, T0, max_steps=30, stop=0.95)
        dt, dr = goal_error(T, GOAL)
        assert progress > 0.95 and steps < 30, (progress, steps)
        assert dt < 0.03 and dr < 15.0, (dt, dr)


@pytest.mark.slow
def test_default_settings_are_accurate(demos, tmp_path):
    """Default options (the YAML's). Prints the training time and rollout accuracy for the record."""
    conf = conf_options()
    conf["progress_bar"] = False
    policy = SpotPolicy(**conf)
    m = policy.train(demos, str(tmp_path / "spot.pt"))
    runner = policy.load(str(tmp_path / "spot.pt"))
    errors = []
    for T0 in new_starts(10):
        T, progress, steps, _ = rollout(runner, T0, max_steps=30, stop=0.95)
        errors.append((*goal_error(T, GOAL), progress, steps))
    e = np.array(errors)
    print(f"\ndefault SPOT: train {m['train_seconds']:.1f} s, {m['n_samples']} samples, loss {m['final_loss']:.4f};"
          f" rollout error mean {100 * e[:, 0].mean():.2f} cm / max {100 * e[:, 0].max():.2f} cm,"
          f" max {e[:, 1].max():.1f} deg, min final progress {e[:, 2].min():.3f}, max steps {int(e[:, 3].max())}")
    assert np.all(e[:, 2] > 0.95) and np.all(e[:, 3] < 30)
    assert np.all(e[:, 0] < 0.015) and np.all(e[:, 1] < 15.0)
