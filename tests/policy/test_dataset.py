import numpy as np
import torch
from scipy.spatial.transform import Rotation

from plugins.policy.dataset import (
    align_hemisphere, augment_obs, batches, build_samples, demo_keyframes, keyframe_indices,
)
from plugins.policy.ema import EMA
from plugins.policy.normalizer import PoseNormalizer
from plugins.policy.net import inference_scheduler
from plugins.policy.options import SpotOptions
from plugins.policy.runner import ddim_coefficients
from plugins.policy.inference_form import DenseLayer, for_inference
from plugins.policy.unet1d import ConditionalUnet1D, Downsample1d, ShortConv1d, Upsample1d
from registry.artifacts import Demo
from registry.se3 import make, to_pose7
from tests.policy.synth import GOAL, make_demos


def test_keyframes_follow_spot_rule():
    demo = make_demos(1)[0]
    T = demo.T_target_grasp
    kf = keyframe_indices(T, 0.05, 20.0)
    assert kf[0] == 0 and kf[-1] == len(T) - 1
    for a, b in zip(kf[:-2], kf[1:-1]):  # every kept frame (but the final one) moved enough
        dt = np.linalg.norm(T[b, :3, 3] - T[a, :3, 3])
        da = np.degrees(Rotation.from_matrix(T[a, :3, :3].T @ T[b, :3, :3]).magnitude())
        assert dt >= 0.05 or da >= 20.0
        assert np.all(np.linalg.norm(T[a + 1:b, :3, 3] - T[a, :3, 3], axis=1) < 0.05)


def test_samples_windows_and_progress():
    demos = make_demos(3)
    s = build_samples(demos, horizon=4, n_obs_steps=1)
    K = [len(d.keyframes) for d in demos]
    assert len(s) == sum(K)
    assert s.obs.shape == (sum(K), 1, 7) and s.actions.shape == (sum(K), 4, 7)
    poses = to_pose7(demos[0].T_target_grasp[demos[0].keyframes])
    np.testing.assert_allclose(s.obs[0, 0], poses[0])
    np.testing.assert_allclose(s.actions[0], poses[1:5])
    last = K[0] - 1  # obs at the last keyframe: the goal, repeated
    np.testing.assert_allclose(s.actions[last], np.repeat(poses[-1:], 4, axis=0))
    np.testing.assert_allclose(s.actions[last][:, :3], np.repeat(GOAL[None, :3, 3], 4, axis=0), atol=1e-9)
    np.testing.assert_allclose(s.progress[:K[0]], np.linspace(0, 1, K[0]))
    # n_obs_steps 2: the first obs repeats at the start
    s2 = build_samples(demos[:1], horizon=4, n_obs_steps=2)
    np.testing.assert_allclose(s2.obs[0, 0], s2.obs[0, 1])
    np.testing.assert_allclose(s2.obs[1], poses[:2])


def test_missing_keyframes_and_progress_are_filled_in():
    d = make_demos(1)[0]
    bare = Demo(scene=0, fps=32.0, T_target_grasp=d.T_target_grasp)
    poses, progress = demo_keyframes(bare)
    assert len(poses) == len(d.keyframes)
    np.testing.assert_allclose(progress, np.linspace(0, 1, len(poses)))


def test_quaternions_stay_in_the_observation_hemisphere():
    # yaw sweeps through pi: to_pose7 flips the sign there, the actions must not
    yaw = np.radians(np.linspace(150, 210, 7))
    T = np.stack([make(Rotation.from_euler("z", y), [0.06 * i, 0, 0]) for i, y in enumerate(yaw)])
    demo = Demo(scene=0, fps=1.0, T_target_grasp=T, keyframes=np.arange(7), progress=np.linspace(0, 1, 7))
    s = build_samples([demo], horizon=4)
    assert np.all(s.obs[:, 0, 6] >= 0)
    dots = np.einsum("nd,nhd->nh", s.obs[:, 0, 3:], s.actions[:, :, 3:])
    assert np.all(dots > 0)
    q = np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0]])
    np.testing.assert_allclose(align_hemisphere(q, q[:1]), [[0, 0, 0, 1.0], [0, 0, 0, 1.0]])


def test_augmentation_bounds():
    s = build_samples(make_demos(2), horizon=4)
    rng = np.random.default_rng(0)
    obs, act = augment_obs(s.obs, s.actions, rng, 5.0, 0.001)
    dt = np.abs(obs[..., :3] - s.obs[..., :3])
    assert dt.max() <= 0.001 + 1e-12 and dt.max() > 0
    ang = (Rotation.from_quat(obs[:, 0, 3:]).inv() * Rotation.from_quat(s.obs[:, 0, 3:])).magnitude()
    assert np.degrees(ang).max() <= 5.0 + 1e-6 and np.degrees(ang).max() > 0.5
    assert np.all(obs[:, -1, 6] >= 0)
    np.testing.assert_allclose(np.abs(act), np.abs(s.actions))


def test_batches_visit_every_sample_once_per_pass():
    s = build_samples(make_demos(2), horizon=4)
    n = len(s)
    stream = batches(s, 7, np.random.default_rng(0))  # no augmentation: the samples themselves
    seen = np.concatenate([next(stream)[2] for _ in range(n)])  # n batches of 7 = 7 passes
    np.testing.assert_allclose(np.sort(seen), np.sort(np.tile(s.progress, 7)))
    obs, act, prog = next(stream)
    assert obs.shape == (7, 1, 7) and act.shape == (7, 4, 7) and prog.shape == (7,)


def test_normalizer_round_trip():
    rng = np.random.default_rng(0)
    q = Rotation.random(50, random_state=1).as_quat()
    poses = np.concatenate([rng.uniform([-0.2, -0.3, 0], [0.2, 0, 0.25], (50, 3)), q], axis=1)
    poses[:, 2] = np.where(np.arange(50) == 0, 0.0, poses[:, 2])
    n = PoseNormalizer.fit(poses)
    x = n.normalize(poses)
    np.testing.assert_allclose(x[:, :3].min(0), -1.0, atol=1e-12)
    np.testing.assert_allclose(x[:, :3].max(0), 1.0, atol=1e-12)
    np.testing.assert_allclose(x[:, 3:], q)
    np.testing.assert_allclose(n.unnormalize(x), poses, atol=1e-12)
    # torch path, and a checkpoint round trip
    n2 = PoseNormalizer.from_state_dict(n.state_dict())
    xt = n2.normalize(torch.as_tensor(poses, dtype=torch.float64))
    np.testing.assert_allclose(xt.numpy(), x, atol=1e-12)
    np.testing.assert_allclose(n2.unnormalize(xt).numpy(), poses, atol=1e-12)
    # quaternions come back unit even if the network's are not
    y = x.copy()
    y[:, 3:] *= 1.7
    np.testing.assert_allclose(np.linalg.norm(n.unnormalize(y)[:, 3:], axis=1), 1.0)
    # a flat axis (all z equal) is centred, not divided by zero
    flat = poses.copy()
    flat[:, 2] = 0.015
    nf = PoseNormalizer.fit(flat)
    assert np.all(np.isfinite(nf.normalize(flat))) and np.allclose(nf.normalize(flat)[:, 2], 0.0)
    np.testing.assert_allclose(nf.unnormalize(nf.normalize(flat)), flat, atol=1e-12)


def test_short_conv_equals_plain_conv():
    torch.manual_seed(0)
    for k in (5, 1):
        c = ShortConv1d(16, 8, k)
        for L in (1, 2, 4, 9):
            x = torch.randn(3, 16, L, requires_grad=True)
            ref = torch.nn.functional.conv1d(x, c.weight, c.bias, padding=k // 2)
            torch.testing.assert_close(c(x), ref)
            with torch.no_grad():
                torch.testing.assert_close(c(x), ref)
                torch.testing.assert_close(c(x), ref)  # from the cached matrix
            g1 = torch.autograd.grad(c(x).sum(), c.weight)[0]
            g2 = torch.autograd.grad(ref.sum(), c.weight)[0]
            torch.testing.assert_close(g1, g2)
    # the cached matrix follows the weights
    with torch.no_grad():
        c.weight.add_(1.0)
        x = torch.randn(1, 16, 4)
        torch.testing.assert_close(c(x), torch.nn.functional.conv1d(x, c.weight, c.bias))


def test_short_resampling_equals_the_convolution():
    torch.manual_seed(0)
    down, up = Downsample1d(6), Upsample1d(6)
    for L in (1, 2, 4):
        x = torch.randn(2, 6, L)
        with torch.no_grad():
            for _ in range(2):  # built, then cached
                torch.testing.assert_close(down(x), torch.nn.functional.conv1d(x, down.weight, down.bias, 2, 1))
                torch.testing.assert_close(up(x), torch.nn.functional.conv_transpose1d(x, up.weight, up.bias, 2, 1))
    with torch.no_grad():
        up.weight.mul_(-2.0)
        torch.testing.assert_close(up(x), torch.nn.functional.conv_transpose1d(x, up.weight, up.bias, 2, 1))
    # and the gradients of training
    x = torch.randn(3, 6, 2, requires_grad=True)
    for layer, ref in ((down, lambda: torch.nn.functional.conv1d(x, down.weight, down.bias, 2, 1)),
                       (up, lambda: torch.nn.functional.conv_transpose1d(x, up.weight, up.bias, 2, 1))):
        for a, b in zip(torch.autograd.grad((layer(x) ** 2).sum(), (x, layer.weight, layer.bias)),
                        torch.autograd.grad((ref() ** 2).sum(), (x, layer.weight, layer.bias))):
            torch.testing.assert_close(a, b)


def test_ddim_coefficients_step_as_diffusers_does():
    opts = SpotOptions()
    sched = inference_scheduler(opts)
    steps = [int(t) for t in sched.timesteps]
    coef = ddim_coefficients(sched, steps)
    g = torch.Generator().manual_seed(0)
    for i, t in enumerate(steps):
        out = 1.5 * torch.randn(1, 4, 7, generator=g)  # partly outside the clip range
        x = torch.randn(1, 4, 7, generator=g)
        ours = coef[i, 0] * out.clamp(-1, 1) + coef[i, 1] * out + coef[i, 2] * x
        torch.testing.assert_close(ours, sched.step(out, t, x).prev_sample)


def test_unet_shapes_for_any_horizon():
    torch.manual_seed(0)
    for blocks in (1, 2):  # SPOT's layout and Diffusion Policy's
        net = ConditionalUnet1D(7, 16, diffusion_step_embed_dim=32, down_dims=(32, 64, 96), kernel_size=5,
                                blocks_per_level=blocks)
        for H in (1, 3, 4, 5, 8):
            x = torch.randn(2, H, 7)
            out = net(x, torch.tensor([3, 50]), torch.randn(2, 16))
            assert out.shape == (2, H, 7)
    # FiLM parameters batched over steps give the same result as one step at a time
    x, g = torch.randn(1, 4, 7), torch.randn(1, 16)
    films = net.condition(torch.tensor([90, 10]), g.expand(2, -1))
    torch.testing.assert_close(net.denoise(x, [f[1:2] for f in films]), net(x, 10, g))


def test_ema_warmup():
    net = torch.nn.Linear(2, 2)
    ema = EMA(net, power=0.75, max_value=0.9999)
    assert ema.decay(0) == 0.0 and ema.decay(1) == 0.0
    d = [ema.decay(s) for s in (2, 10, 100, 1000, 10**9)]
    assert all(a < b for a, b in zip(d, d[1:-1])) and d[-1] == 0.9999
    assert abs(ema.decay(10) - (1 - 10 ** -0.75)) < 1e-12
    with torch.no_grad():
        net.weight.fill_(3.0)
    ema.update(net)  # decay 0 at the first update: a copy
    torch.testing.assert_close(ema.model.weight, net.weight)


def test_the_inference_form_denoises_as_the_net():
    """At batch 1 and its horizon, the U-Net with its short layers as dense products (and kernel-1 ones
    as pointwise products) gives the net's output to rounding, built for that horizon or not."""
    torch.manual_seed(0)
    for blocks in (1, 2):
        for H in (1, 3, 4, 5, 8):
            for built_for in (H, None):
                net = ConditionalUnet1D(7, 16, diffusion_step_embed_dim=32, down_dims=(32, 64, 96), kernel_size=5,
                                        blocks_per_level=blocks, horizon=built_for).eval()
                fast = for_inference(net, H, 7, 16)
                assert any(isinstance(m, DenseLayer) for m in fast.modules())
                x, g = torch.randn(1, H, 7), torch.randn(1, 16)
                with torch.no_grad():
                    films = net.condition(torch.tensor([37]), g)
                    torch.testing.assert_close(fast.denoise(x, films), net.denoise(x, films), rtol=1e-5, atol=1e-5)
    assert net.final[1].weight.requires_grad  # the net itself is left as it was
