"""SPOT end to end on synthetic relative demonstrations: train, save, load, closed-loop rollout."""
import os
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import registry
from plugins.policy import checkpoint
from plugins.policy.net import SpotNet, inference_scheduler
from plugins.policy.normalizer import PoseNormalizer
from plugins.policy.runner import SpotRunner
from plugins.policy.spot import SpotPolicy
from registry import options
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


def test_plugin_loads_with_the_yaml_options():
    plugin = registry.load("policy", "spot", **conf_options())
    assert isinstance(plugin, SpotPolicy) and isinstance(plugin, PolicyPlugin)
    assert plugin.opts == SpotPolicy.Options() and plugin.options == options.as_dict(SpotPolicy.Options())


@pytest.mark.parametrize("override, message", [
    (dict(train_steps=0), "policy.train_steps: must be >= 1"),
    (dict(horizon="abc"), "policy.horizon: expected an integer, got 'abc'"),
    (dict(batch_size=0), "policy.batch_size: must be >= 1"),
    (dict(num_inference_steps=101), "policy.num_inference_steps: must be <= num_train_timesteps"),
    (dict(num_inference_steps=0), "policy.num_inference_steps: must be >= 1"),
    (dict(lr=0), "policy.lr: must be > 0"),
    (dict(prediction_type="epsilon"), "policy.prediction_type:"),
    (dict(down_dims=[]), "policy.down_dims:"),
    (dict(betas=[0.9]), "policy.betas: expected 2 values"),
    (dict(no_such_option=1), "policy.no_such_option: not an option"),
])
def test_bad_options_fail_at_construction(override, message):
    with pytest.raises(options.ConfigError) as e:
        SpotPolicy(**override)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)
    with pytest.raises(options.ConfigError):
        registry.load("policy", "spot", **{**conf_options(), **override})


def test_training_metrics_and_checkpoint(trained, demos):
    _, path, m = trained
    assert path.is_file()
    assert os.listdir(path.parent) == [path.name]  # written atomically: no temporary file left
    assert m["n_samples"] == sum(len(d.keyframes) for d in demos)
    assert m["train_seconds"] > 0 and np.isfinite(m["final_loss"])
    steps = [s for s, _ in m["loss_curve"]]
    assert steps[0] == 50 and steps[-1] == TINY["train_steps"]
    assert m["loss_curve"][-1][1] < 0.5 * m["loss_curve"][0][1]
    ckpt = torch.load(path, weights_only=True)
    assert set(ckpt) >= {"config", "normalizer", "state_dict"}
    assert ckpt["config"]["down_dims"] == TINY["down_dims"]
    # the config inside is the options, as a plain dict, and reads back as the same options
    assert ckpt["config"] == options.plain(SpotPolicy(**TINY).options)
    assert checkpoint.load(str(path)).opts == SpotPolicy(**TINY).opts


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
    runner.reset(SpotPolicy.Options().seed)
    np.testing.assert_allclose(runner.predict(T0)[0], poses)


def _full_kernels(net: SpotNet, opts, fill: float) -> SpotNet:
    """The same net with every kernel tap: the trimmed weights in their taps, ``fill`` in the others."""
    full = SpotNet(opts.n_obs_steps, opts.encoder_dims, opts.down_dims, opts.kernel_size,
                   opts.diffusion_step_embed_dim, opts.blocks_per_level)
    state = full.state_dict()
    trimmed = dict(net.named_modules())
    with torch.no_grad():
        for k, v in net.state_dict().items():
            if state[k].shape == v.shape:
                state[k].copy_(v)
            else:
                lo = trimmed[k.rsplit(".", 1)[0]].first_tap
                state[k].fill_(fill)
                state[k][:, :, lo:lo + v.shape[-1]] = v
    return full


def test_the_net_leaves_out_the_taps_that_meet_only_padding_and_predicts_the_same(trained, demos):
    """At horizon 4 the deeper levels run at lengths 2 and 1: their outer kernel taps never meet data.
    The net built for its horizon leaves them out (the checkpoint too), its weights are drawn as the
    whole kernels' are, and it predicts exactly as the whole net does, whatever the left-out taps hold."""
    policy, path, _ = trained
    ck = checkpoint.load(str(path))
    o = ck.opts
    full = _full_kernels(ck.net, o, fill=0.5)
    n_full = sum(v.numel() for v in full.state_dict().values())
    assert sum(v.numel() for v in torch.load(path, weights_only=True)["state_dict"].values()) < 0.75 * n_full
    whole = SpotRunner(full, ck.normalizer, inference_scheduler(o), o.horizon, o.n_obs_steps, o.seed)
    loaded = policy.load(str(path))
    for T in demos[0].T_target_grasp[:5]:
        a, pa = whole.predict_pose7(T)
        b, pb = loaded.predict_pose7(T)
        np.testing.assert_array_equal(a, b)
        assert pa == pb
    torch.manual_seed(3)
    drawn = SpotNet.from_options(o)
    torch.manual_seed(3)
    reference = _full_kernels(drawn, o, fill=np.nan).state_dict()  # the drawn net's weights, whole
    torch.manual_seed(3)
    for k, v in SpotNet(o.n_obs_steps, o.encoder_dims, o.down_dims, o.kernel_size, o.diffusion_step_embed_dim,
                        o.blocks_per_level).state_dict().items():
        kept = ~reference[k].isnan()
        assert torch.equal(v[kept], reference[k][kept]), k
    assert sum(v.numel() for v in drawn.parameters()) < 0.75 * n_full


def _episode(runner, poses):
    return [runner.predict_pose7(T) for T in poses]


def _assert_same(a, b):
    for (pa, ga), (pb, gb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(pa, pb)
        assert ga == gb


def _differs(a, b) -> bool:
    return any(not np.array_equal(pa, pb) for (pa, _), (pb, _) in zip(a, b))


def _reset_checks(runner, seq, other):
    """After ``reset(7)`` the predictions for ``seq`` are the same whatever ran before."""
    runner.reset(7)
    clean = _episode(runner, seq)
    for before in ([], other, other + other):  # earlier predictions, and earlier resets
        runner.reset(3)
        _episode(runner, before)
        runner.reset(11)
        _episode(runner, before[:2])
        runner.reset(7)
        _assert_same(_episode(runner, seq), clean)
    runner.reset(8)  # (the check means something: another seed gives other predictions)
    assert _differs(_episode(runner, seq), clean)
    return clean


def test_reset_makes_episodes_independent(trained, demos):
    policy, path, _ = trained
    runner = policy.load(str(path))
    seq = list(demos[3].T_target_grasp[demos[3].keyframes[:4]])
    other = list(demos[5].T_target_grasp[demos[5].keyframes[:3]])
    clean = _reset_checks(runner, seq, other)
    fresh = policy.load(str(path))  # a fresh runner: the same as any other after reset(7)
    fresh.reset(7)
    _assert_same(_episode(fresh, seq), clean)


def test_reset_forgets_the_observation_history(demos):
    """With two observation steps the history enters the prediction: reset must clear it."""
    torch.manual_seed(0)
    opts = SpotPolicy.Options(n_obs_steps=2, down_dims=(16, 32), diffusion_step_embed_dim=16,
                              encoder_dims=(32,))
    poses = np.concatenate([d.T_target_grasp for d in demos[:3]])
    normalizer = PoseNormalizer.fit(np.array([np.r_[T[:3, 3], 0, 0, 0, 1] for T in poses]))
    runner = SpotRunner(SpotNet.from_options(opts), normalizer, inference_scheduler(opts), opts.horizon,
                        opts.n_obs_steps, seed=0)
    seq = list(demos[0].T_target_grasp[demos[0].keyframes[:4]])
    other = list(demos[1].T_target_grasp[demos[1].keyframes[-3:]])
    clean = _reset_checks(runner, seq, other)
    # only the generator reseeded, the history kept: other predictions (so the history matters)
    runner.reset(7)
    _episode(runner, other)
    runner.generator.manual_seed(7)
    assert _differs(_episode(runner, seq), clean)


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
