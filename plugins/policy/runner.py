"""Closed-loop use of a trained SPOT policy: EMA weights, DDIM sampling, one episode at a time.

One call (encoder, every step's FiLM parameters, the ten DDIM steps, the progress head) is traced once
into a frozen TorchScript graph (``Sampler``): at batch 1 the network is small enough that Python's and
the dispatcher's per-layer overhead was most of a call's time. The trace runs the U-Net's inference form
(``inference_form.for_inference``: the short layers as one dense product each), which has fewer operations. The DDIM update is diffusers' (eta 0),
reduced to three weights per step computed from its scheduler (``ddim_coefficients``)."""
from __future__ import annotations

import warnings

import numpy as np
import torch
from torch import nn

from plugins.policy import checkpoint
from plugins.policy.dataset import align_hemisphere
from plugins.policy.net import POSE_DIM, SpotNet, inference_scheduler
from plugins.policy.normalizer import PoseNormalizer
from plugins.policy.inference_form import for_inference
from registry.contracts import PolicyRunner
from registry.se3 import from_pose7, to_pose7


class Sampler(nn.Module):
    """Normalised observation (1 x n_obs x 7) and initial noise (1 x H x 7) -> denoised actions, progress
    logit: the whole of one prediction, the scheduler's timesteps fixed."""

    def __init__(self, net: SpotNet, scheduler, timesteps: list[int], unet: nn.Module | None = None):
        super().__init__()
        self.net, self.scheduler, self.timesteps = net, scheduler, timesteps
        self.unet = net.unet if unet is None else unet  # the denoiser: the net's, or its inference form
        self.register_buffer("t", torch.as_tensor(timesteps))
        self.register_buffer("coef", ddim_coefficients(scheduler, timesteps))
        self.clip = float(scheduler.config.clip_sample_range) if scheduler.config.clip_sample else None

    def forward(self, obs_n: torch.Tensor, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        feat = self.net.encode(obs_n)
        # FiLM parameters of all DDIM steps in one batched pass, then one trunk pass per step
        films = self.unet.condition(self.t, feat.expand(len(self.timesteps), -1))
        x = noise
        for i in range(len(self.timesteps)):
            out = self.unet.denoise(x, [f[i:i + 1] for f in films])
            x0 = out if self.clip is None else out.clamp(-self.clip, self.clip)
            x = self.coef[i, 0] * x0 + self.coef[i, 1] * out + self.coef[i, 2] * x
        return x, self.net.progress_logit(feat)

    def compiled(self, n_obs_steps: int, horizon: int) -> torch.jit.ScriptModule:
        """At this horizon and batch 1, with the U-Net's inference form (``inference_form.for_inference``), traced
        and frozen (the weights folded in as constants)."""
        for p in self.parameters():
            p.requires_grad_(False)
        unet = self.net.unet
        cond_dim = unet.blocks[0].cond_encoder[1].in_features - unet.step_encoder[-1].out_features
        fast = Sampler(self.net, self.scheduler, self.timesteps,
                       for_inference(unet, horizon, POSE_DIM, cond_dim)).to(self.t.device)
        example = (torch.zeros(1, n_obs_steps, POSE_DIM, device=self.t.device),
                   torch.zeros(1, horizon, POSE_DIM, device=self.t.device))
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)  # shapes and timesteps are fixed here
            fast.eval()(*example)  # fills the layers' matrix caches: the trace takes them as constants
            return torch.jit.freeze(torch.jit.trace(fast, example, check_trace=False))


def ddim_coefficients(scheduler, timesteps: list[int]) -> torch.Tensor:
    """Deterministic DDIM (eta 0) with the clean sample predicted is linear in three things: the clipped
    prediction, the prediction and the sample. Per step, their weights (T x 3) from the scheduler's own
    ``alphas_cumprod``: three operations a step instead of the scheduler's few dozen (a test checks
    them against ``scheduler.step``)."""
    ac = scheduler.alphas_cumprod.double()
    stride = scheduler.config.num_train_timesteps // scheduler.num_inference_steps
    rows = []
    for t in timesteps:
        a_t = ac[t]
        a_prev = ac[t - stride] if t - stride >= 0 else torch.as_tensor(scheduler.final_alpha_cumprod).double()
        # x_prev = sqrt(a_prev) x0 + sqrt(1 - a_prev) eps, eps = (x_t - sqrt(a_t) out) / sqrt(1 - a_t)
        k = (1 - a_prev).sqrt() / (1 - a_t).sqrt()
        rows.append(torch.stack([a_prev.sqrt(), -k * a_t.sqrt(), k]))
    return torch.stack(rows).float()


class SpotRunner(PolicyRunner):
    """Predicts the next ``horizon`` poses from the last ``n_obs_steps`` observed ones.

    ``reset(seed)`` starts an episode: the observation history is forgotten and the generator of the
    initial sampling noise is seeded with ``seed``, so the predictions of an episode depend on its
    seed and its observations only. A new runner starts as after ``reset(seed)``."""

    def __init__(self, net: SpotNet, normalizer: PoseNormalizer, scheduler, horizon: int,
                 n_obs_steps: int, seed: int = 0, device="cpu"):
        self.device = torch.device(device)
        self.net = net.to(self.device).eval()
        self.normalizer = normalizer
        self.horizon, self.n_obs_steps = int(horizon), int(n_obs_steps)
        self.scheduler = scheduler  # DDIM, its timesteps set
        self.timesteps = [int(t) for t in self.scheduler.timesteps]
        self.sampler = Sampler(self.net, self.scheduler, self.timesteps).to(self.device)
        self._compiled = self.sampler.compiled(self.n_obs_steps, self.horizon)
        self.reset(seed)

    def __getstate__(self) -> dict:
        """Pickled (to an evaluator's worker process) without its traced graph, which TorchScript cannot
        pickle: it is traced again when loaded, under the torch thread count it ran with. An episode
        starts with ``reset``, so the sampling noise's state need not travel."""
        return {"net": self.net, "normalizer": self.normalizer, "scheduler": self.scheduler,
                "horizon": self.horizon, "n_obs_steps": self.n_obs_steps, "device": str(self.device),
                "threads": torch.get_num_threads()}

    def __setstate__(self, state: dict) -> None:
        state = dict(state)
        torch.set_num_threads(state.pop("threads"))
        self.__init__(**state)

    @classmethod
    def from_checkpoint(cls, path: str, device="cpu") -> "SpotRunner":
        ck = checkpoint.load(path)
        o = ck.opts
        return cls(ck.net, ck.normalizer, inference_scheduler(o), o.horizon, o.n_obs_steps, o.seed, device)

    def reset(self, seed: int) -> None:
        """Start a new episode: forget the observation history and reseed the sampling noise."""
        self.generator = torch.Generator(self.device).manual_seed(int(seed))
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
        noise = torch.randn((1, self.horizon, POSE_DIM), generator=self.generator, device=self.device)
        x, logit = self._compiled(obs_n, noise)
        actions = self.normalizer.unnormalize(x[0].double().cpu().numpy())
        return actions, float(torch.sigmoid(logit)[0])
