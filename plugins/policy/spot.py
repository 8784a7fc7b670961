"""SPOT: an object-centric diffusion policy over SE(3) poses of the grasped object.

The state is the grasped object's pose relative to the target's first-frame pose, as
``[x, y, z, qx, qy, qz, qw]``. From the current pose the policy denoises the next ``horizon`` keyframe
poses and, from a separate head, predicts how far along the task the current pose is.

Timing, with ``n_obs_steps`` = 1 and ``horizon`` = 4 (one step = one keyframe)::

    keyframe   t    t+1  t+2  t+3  t+4
    obs        o
    action          a    a    a    a        predicted: H = 4 poses
    executed        x                       the first; then observe again at t+1 and re-plan
    progress   p                            of the observed pose (the move ends once p > 0.95)

Pieces: ``PoseNormalizer`` (translation -> [-1, 1] by the data's min/max, quaternions unit-normalised,
saved in the checkpoint), an MLP pose encoder, a FiLM-conditioned 1-D U-Net (``unet1d``), a progress
head with a sigmoid, DDPM training (the clean sample is predicted) and DDIM sampling, EMA weights for
inference. Loss: MSE(translation) + MSE(quaternion) + ``progress_weight`` * BCE(progress).

Ours, not SPOT's: ``progress_lr_scale`` (the progress head learns at ``lr`` times it; 1 is SPOT). With
Adam the loss weight hardly changes how fast the head's own weights move, and at ``lr`` = 1e-4 the ~1000
steps a CPU affords leave the head short of the > 0.95 that ends a rollout; the denoiser keeps ``lr``.
The FiLM parameters of all DDIM steps are computed in one batched pass before sampling (same values).
"""
from __future__ import annotations

import copy
import os
import tempfile
import time

import numpy as np
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation
from torch import nn
from tqdm.auto import tqdm

from plugins.policy.dataset import PolicySamples, align_hemisphere, build_samples
from plugins.policy.normalizer import PoseNormalizer
from plugins.policy.unet1d import ConditionalUnet1D
from registry.artifacts import Demo
from registry.contracts import PolicyPlugin, PolicyRunner
from registry.se3 import from_pose7, to_pose7

POSE_DIM = 7
CHECKPOINT_FORMAT = "marionette.policy.spot/1"


# ---------------------------------------------------------------------------------------------------
# network
# ---------------------------------------------------------------------------------------------------
def mlp(dims: list[int], out_act: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        layers.append(nn.Linear(a, b))
        if out_act or i < len(dims) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class SpotNet(nn.Module):
    """Pose encoder (obs -> feature), denoiser (noisy actions | feature, step) and progress head."""

    def __init__(self, cfg: dict):
        super().__init__()
        obs_dim = POSE_DIM * cfg["n_obs_steps"]
        enc = [obs_dim, *cfg["encoder_dims"]]
        self.encoder = mlp(enc)
        feat = enc[-1]
        self.unet = ConditionalUnet1D(
            input_dim=POSE_DIM,
            global_cond_dim=feat,
            diffusion_step_embed_dim=cfg["diffusion_step_embed_dim"],
            down_dims=tuple(cfg["down_dims"]),
            kernel_size=cfg["kernel_size"],
        )
        self.progress_head = mlp([feat, feat, 1], out_act=False)

    def encode(self, obs_n: torch.Tensor) -> torch.Tensor:
        """B x n_obs x 7 normalised poses -> B x F."""
        return self.encoder(obs_n.flatten(1))

    def denoise(self, x: torch.Tensor, t, feat: torch.Tensor) -> torch.Tensor:
        return self.unet(x, t, feat)

    def progress_logit(self, feat: torch.Tensor) -> torch.Tensor:
        return self.progress_head(feat).squeeze(-1)


class EMA:
    """Exponential moving average of weights with Diffusion Policy's warm-up:
    ``decay = 1 - (1 + step) ** -power``, clamped to ``[0, max_value]`` (0 at the first update)."""

    def __init__(self, model: nn.Module, power: float = 0.75, max_value: float = 0.9999):
        self.model = copy.deepcopy(model).eval().requires_grad_(False)
        self.power, self.max_value = power, max_value
        self.step_count = 0

    def decay(self, step: int) -> float:
        step = step - 1
        if step <= 0:
            return 0.0
        return float(min(max(1.0 - (1.0 + step) ** -self.power, 0.0), self.max_value))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        d = self.decay(self.step_count)
        ema_p = list(self.model.parameters())
        src_p = [p.detach() for p in model.parameters()]
        torch._foreach_lerp_(ema_p, src_p, 1.0 - d)
        for b_ema, b in zip(self.model.buffers(), model.buffers()):
            b_ema.copy_(b)
        self.step_count += 1


# ---------------------------------------------------------------------------------------------------
# schedulers
# ---------------------------------------------------------------------------------------------------
def _scheduler_kwargs(cfg: dict) -> dict:
    return dict(
        num_train_timesteps=cfg["num_train_timesteps"],
        beta_schedule=cfg["beta_schedule"],
        clip_sample=cfg["clip_sample"],
        prediction_type=cfg["prediction_type"],
    )


def train_scheduler(cfg: dict):
    from diffusers import DDPMScheduler

    return DDPMScheduler(**_scheduler_kwargs(cfg), variance_type="fixed_small")


def inference_scheduler(cfg: dict):
    from diffusers import DDIMScheduler

    s = DDIMScheduler(**_scheduler_kwargs(cfg), set_alpha_to_one=True, steps_offset=0)
    s.set_timesteps(cfg["num_inference_steps"])
    return s


# ---------------------------------------------------------------------------------------------------
# augmentation
# ---------------------------------------------------------------------------------------------------
def augment_obs(obs: np.ndarray, actions: np.ndarray, rng: np.random.Generator, rot_deg: float,
                trans: float) -> tuple[np.ndarray, np.ndarray]:
    """SPOT's pose noise on the observations: a rotation about a random axis by up to ``rot_deg``
    and a translation of up to ``trans`` per axis, the same for all obs steps of a sample. The current
    obs is put back to qw >= 0 and every other quaternion re-aligned to its hemisphere."""
    obs, actions = obs.copy(), actions.copy()
    B, n, _ = obs.shape
    if rot_deg > 0:
        axis = rng.normal(size=(B, 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        angle = np.radians(rot_deg) * rng.uniform(size=(B, 1))
        noise = Rotation.from_rotvec(np.repeat(axis * angle, n, axis=0))
        q = (noise * Rotation.from_quat(obs[..., 3:].reshape(-1, 4))).as_quat()
        obs[..., 3:] = q.reshape(B, n, 4)
    if trans > 0:
        obs[..., :3] += rng.uniform(-trans, trans, size=(B, 1, 3))
    ref = obs[:, -1:, 3:]
    ref = ref * np.where(ref[..., 3:] < 0, -1.0, 1.0)
    obs[..., 3:] = align_hemisphere(obs[..., 3:], ref)
    actions[..., 3:] = align_hemisphere(actions[..., 3:], ref)
    return obs, actions


class _Batches:
    """Indices in batches, cycling through fresh permutations (every sample once per pass)."""

    def __init__(self, n: int, batch_size: int, rng: np.random.Generator):
        self.n, self.batch_size, self.rng = n, batch_size, rng
        self.queue = np.empty(0, dtype=np.int64)

    def next(self) -> np.ndarray:
        while len(self.queue) < self.batch_size:
            self.queue = np.concatenate([self.queue, self.rng.permutation(self.n)])
        out, self.queue = self.queue[: self.batch_size], self.queue[self.batch_size:]
        return out


# ---------------------------------------------------------------------------------------------------
# plugin
# ---------------------------------------------------------------------------------------------------
class SpotPolicy(PolicyPlugin):
    version = "1"

    def __init__(
        self,
        horizon: int = 4,
        n_obs_steps: int = 1,
        encoder_dims: list[int] = (64, 64),
        down_dims: list[int] = (128, 256, 384),
        kernel_size: int = 5,
        diffusion_step_embed_dim: int = 128,
        num_train_timesteps: int = 100,
        beta_schedule: str = "squaredcos_cap_v2",
        prediction_type: str = "sample",
        clip_sample: bool = True,
        num_inference_steps: int = 10,
        lr: float = 1e-4,
        betas: list[float] = (0.95, 0.999),
        weight_decay: float = 1e-6,
        batch_size: int = 128,
        warmup_steps: int = 500,
        train_steps: int = 1000,
        ema_power: float = 0.75,
        ema_max: float = 0.9999,
        progress_weight: float = 0.1,
        progress_lr_scale: float = 20.0,
        aug_rot_deg: float = 5.0,
        aug_trans: float = 0.001,
        seed: int = 0,
        device: str = "cpu",
        num_threads: int = 1,
        progress_bar: bool = True,
    ):
        cfg = dict(
            horizon=int(horizon), n_obs_steps=int(n_obs_steps),
            encoder_dims=[int(v) for v in encoder_dims], down_dims=[int(v) for v in down_dims],
            kernel_size=int(kernel_size), diffusion_step_embed_dim=int(diffusion_step_embed_dim),
            num_train_timesteps=int(num_train_timesteps), beta_schedule=str(beta_schedule),
            prediction_type=str(prediction_type), clip_sample=bool(clip_sample),
            num_inference_steps=int(num_inference_steps), lr=float(lr),
            betas=[float(v) for v in betas], weight_decay=float(weight_decay),
            batch_size=int(batch_size), warmup_steps=int(warmup_steps), train_steps=int(train_steps),
            ema_power=float(ema_power), ema_max=float(ema_max), progress_weight=float(progress_weight),
            progress_lr_scale=float(progress_lr_scale),
            aug_rot_deg=float(aug_rot_deg), aug_trans=float(aug_trans), seed=int(seed),
            device=str(device), num_threads=int(num_threads), progress_bar=bool(progress_bar),
        )
        if cfg["prediction_type"] != "sample":
            # the loss splits translation and quaternion of the clean sample
            raise ValueError("SpotPolicy predicts the clean sample: prediction_type must be 'sample'")
        super().__init__(**cfg)
        self.cfg = cfg

    def _device(self) -> torch.device:
        dev = self.cfg["device"]
        if dev.startswith("cuda") and not torch.cuda.is_available():
            dev = "cpu"
        return torch.device(dev)

    def train(self, demos: list[Demo], out_path: str) -> dict:
        """One sample per demo keyframe (``dataset.build_samples``); saves the EMA weights, the fitted
        normaliser and the config to ``out_path`` (atomically) and returns the training metrics."""
        threads = torch.get_num_threads()
        if self.cfg["num_threads"] > 0:
            torch.set_num_threads(self.cfg["num_threads"])
        try:
            return self._train(demos, out_path)
        finally:
            torch.set_num_threads(threads)

    def _train(self, demos: list[Demo], out_path: str) -> dict:
        cfg = self.cfg
        t0 = time.perf_counter()
        device = self._device()
        rng = np.random.default_rng(cfg["seed"])
        torch.manual_seed(cfg["seed"])
        gen = torch.Generator(device).manual_seed(cfg["seed"])

        data: PolicySamples = build_samples(demos, cfg["horizon"], cfg["n_obs_steps"])
        normalizer = PoseNormalizer.fit(np.concatenate([data.obs.reshape(-1, 7), data.actions.reshape(-1, 7)]))
        progress_all = torch.as_tensor(data.progress, dtype=torch.float32, device=device)

        net = SpotNet(cfg).to(device)
        ema = EMA(net, cfg["ema_power"], cfg["ema_max"])
        opt = _adamw(net, cfg)
        from diffusers.optimization import get_cosine_schedule_with_warmup

        lr_sched = get_cosine_schedule_with_warmup(opt, cfg["warmup_steps"], cfg["train_steps"])
        noise_sched = train_scheduler(cfg)
        batches = _Batches(len(data), cfg["batch_size"], rng)

        curve, window, loss_val = [], [], float("nan")
        bar = tqdm(range(cfg["train_steps"]), desc="spot", disable=not cfg["progress_bar"],
                   mininterval=1.0, leave=False)
        net.train()
        for step in bar:
            idx = batches.next()
            obs, act = augment_obs(data.obs[idx], data.actions[idx], rng, cfg["aug_rot_deg"], cfg["aug_trans"])
            obs_n = torch.as_tensor(normalizer.normalize(obs), dtype=torch.float32, device=device)
            act_n = torch.as_tensor(normalizer.normalize(act), dtype=torch.float32, device=device)

            feat = net.encode(obs_n)
            noise = torch.randn(act_n.shape, generator=gen, device=device)
            t = torch.randint(0, cfg["num_train_timesteps"], (len(idx),), generator=gen, device=device)
            pred = net.denoise(noise_sched.add_noise(act_n, noise, t), t, feat)
            loss = (
                F.mse_loss(pred[..., :3], act_n[..., :3])
                + F.mse_loss(pred[..., 3:], act_n[..., 3:])
                + cfg["progress_weight"] * F.binary_cross_entropy_with_logits(
                    net.progress_logit(feat), progress_all[idx])
            )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            lr_sched.step()
            ema.update(net)

            loss_val = float(loss.detach())
            window.append(loss_val)
            if (step + 1) % 50 == 0 or step + 1 == cfg["train_steps"]:
                curve.append((step + 1, float(np.mean(window))))
                window = []
                bar.set_postfix(loss=f"{curve[-1][1]:.4f}")
        bar.close()
        train_seconds = time.perf_counter() - t0

        metrics = {
            "final_loss": curve[-1][1] if curve else loss_val,
            "train_seconds": train_seconds,
            "n_samples": len(data),
            "n_demos": len(demos),
            "loss_curve": curve,
        }
        ckpt = {
            "format": CHECKPOINT_FORMAT,
            "config": dict(cfg),
            "normalizer": normalizer.state_dict(),
            "state_dict": {k: v.detach().cpu() for k, v in ema.model.state_dict().items()},
            "metrics": {k: v for k, v in metrics.items() if k != "loss_curve"},
        }
        _atomic_save(ckpt, out_path)
        return metrics

    def load(self, path: str) -> "SpotRunner":
        # batch-1 inference gains nothing from threads, and oversubscribed OpenMP threads on a busy
        # machine make each call many times slower: the runner's process keeps num_threads
        if self.cfg["num_threads"] > 0:
            torch.set_num_threads(self.cfg["num_threads"])
        return SpotRunner.from_checkpoint(path, device=self._device())


def _adamw(net: "SpotNet", cfg: dict) -> torch.optim.Optimizer:
    head = list(net.progress_head.parameters())
    ids = {id(p) for p in head}
    groups = [
        {"params": [p for p in net.parameters() if id(p) not in ids], "lr": cfg["lr"]},
        {"params": head, "lr": cfg["lr"] * cfg["progress_lr_scale"]},
    ]
    kw = dict(betas=tuple(cfg["betas"]), weight_decay=cfg["weight_decay"])
    try:  # the fused kernel is several times faster on CPU too; the same update rule
        return torch.optim.AdamW(groups, fused=True, **kw)
    except (RuntimeError, TypeError):
        return torch.optim.AdamW(groups, **kw)


def _atomic_save(obj, path: str) -> None:
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".pt", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(obj, f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


# ---------------------------------------------------------------------------------------------------
# runner
# ---------------------------------------------------------------------------------------------------
class SpotRunner(PolicyRunner):
    """Closed-loop use of a trained SPOT policy (EMA weights, DDIM sampling).

    The initial noise comes from a generator seeded by the config's ``seed`` when the runner is made
    (and by ``reset``), so a fresh runner replays the same sequence of predictions."""

    def __init__(self, net: SpotNet, normalizer: PoseNormalizer, cfg: dict, device=torch.device("cpu")):
        self.net = net.to(device).eval()
        self.normalizer = normalizer
        self.cfg = cfg
        self.device = torch.device(device)
        self.horizon = cfg["horizon"]
        self.n_obs_steps = cfg["n_obs_steps"]
        self.scheduler = inference_scheduler(cfg)
        self.timesteps = [int(t) for t in self.scheduler.timesteps]
        self._t = torch.as_tensor(self.timesteps, device=self.device)
        self.reset()

    @classmethod
    def from_checkpoint(cls, path: str, device="cpu") -> "SpotRunner":
        ckpt = torch.load(path, map_location=device, weights_only=True)
        if ckpt.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a SPOT checkpoint (format {ckpt.get('format')!r})")
        cfg = ckpt["config"]
        net = SpotNet(cfg)
        net.load_state_dict(ckpt["state_dict"])
        return cls(net, PoseNormalizer.from_state_dict(ckpt["normalizer"]), cfg, device)

    def reset(self, seed: int | None = None) -> None:
        """Forget the observation history and reseed the sampling noise."""
        self.generator = torch.Generator(self.device).manual_seed(self.cfg["seed"] if seed is None else seed)
        self._history: list[np.ndarray] = []

    def _obs(self, T_target_grasp: np.ndarray) -> np.ndarray:
        p = to_pose7(np.asarray(T_target_grasp, dtype=np.float64))
        self._history = (self._history + [p])[-self.n_obs_steps:]
        obs = np.stack([self._history[0]] * (self.n_obs_steps - len(self._history)) + self._history)
        obs[:, 3:] = align_hemisphere(obs[:, 3:], obs[-1:, 3:])
        return obs

    def predict(self, T_target_grasp: np.ndarray) -> tuple[np.ndarray, float]:
        """Current ``T_target_grasp`` (4 x 4) -> the next ``horizon`` poses (H x 4 x 4), progress."""
        actions, progress = self.predict_pose7(T_target_grasp)
        return from_pose7(actions), progress

    @torch.inference_mode()
    def predict_pose7(self, T_target_grasp: np.ndarray) -> tuple[np.ndarray, float]:
        """As ``predict``, with the poses as H x 7 ``[x, y, z, qx, qy, qz, qw]`` (unit quaternions,
        in the hemisphere of the observation's)."""
        obs = self._obs(T_target_grasp)
        obs_n = torch.as_tensor(self.normalizer.normalize(obs)[None], dtype=torch.float32, device=self.device)
        feat = self.net.encode(obs_n)
        x = torch.randn((1, self.horizon, POSE_DIM), generator=self.generator, device=self.device)
        # FiLM parameters of all DDIM steps in one batched pass, then one trunk pass per step
        films = self.net.unet.condition(self._t, feat.expand(len(self.timesteps), -1))
        for i, t in enumerate(self.timesteps):
            out = self.net.unet.denoise(x, [f[i:i + 1] for f in films])
            x = self.scheduler.step(out, t, x).prev_sample
        actions = self.normalizer.unnormalize(x[0].double().cpu().numpy())
        progress = float(torch.sigmoid(self.net.progress_logit(feat))[0])
        return actions, progress
