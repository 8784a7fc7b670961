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

Pieces, one module each: the options (``options``), training samples, their augmentation and batching
(``dataset``), ``PoseNormalizer`` (translation -> [-1, 1] by the data's min/max, quaternions
unit-normalised, saved in the checkpoint; ``normalizer``), the network (an MLP pose encoder, a
FiLM-conditioned 1-D U-Net from ``unet1d``, a progress head with a sigmoid) and its DDPM / DDIM
schedulers (``net``), the EMA of the weights used for inference (``ema``), the training loop and loss
(``train``), the checkpoint file (``checkpoint``) and the closed-loop runner (``runner``). This module is
the plugin that ties them together. Loss: MSE(translation) + MSE(quaternion) + ``progress_weight`` *
BCE(progress).

Ours, not SPOT's: ``progress_lr_scale`` (the progress head learns at ``lr`` times it; 1 is SPOT). With
Adam the loss weight hardly changes how fast the head's own weights move, and at ``lr`` = 1e-4 the ~1000
steps a CPU affords leave the head short of the > 0.95 that ends a rollout; the denoiser keeps ``lr``.
The FiLM parameters of all DDIM steps are computed in one batched pass before sampling (same values).
"""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from plugins.policy.options import SpotOptions
from registry.artifacts import Demo
from registry.contracts import PolicyPlugin

if TYPE_CHECKING:
    import torch

    from plugins.policy.runner import SpotRunner

# torch and the modules on it are imported where they are used: importing torch takes ~2 s, and an
# identical rerun (every node cached) neither trains nor runs a policy


class SpotPolicy(PolicyPlugin):
    version = "1"
    Options = SpotOptions  # every option of conf/policy/spot.yaml, with its default and range checks
    opts: SpotOptions

    def _device(self) -> "torch.device":
        import torch

        dev = self.opts.device
        if dev.startswith("cuda") and not torch.cuda.is_available():
            dev = "cpu"
        return torch.device(dev)

    def train(self, demos: list[Demo], out_path: str) -> dict:
        """One sample per demo keyframe (``dataset.build_samples``); saves the EMA weights, the fitted
        normaliser and the options to ``out_path`` (atomically) and returns the training metrics."""
        import torch

        threads = torch.get_num_threads()
        if (n := self.opts.train_threads or self.opts.num_threads) > 0:
            torch.set_num_threads(n)
        try:
            return self._train(demos, out_path)
        finally:
            torch.set_num_threads(threads)

    def _train(self, demos: list[Demo], out_path: str) -> dict:
        import torch

        from plugins.policy import checkpoint
        from plugins.policy.dataset import PolicySamples, batches, build_samples
        from plugins.policy.ema import EMA
        from plugins.policy.net import POSE_DIM, SpotNet, train_scheduler
        from plugins.policy.normalizer import PoseNormalizer
        from plugins.policy.train import make_optimizer, train_loop

        o = self.opts
        t0 = time.perf_counter()
        device = self._device()
        # the order of seeding and drawing is part of the results: numpy draws the batches and their
        # augmentation, the global torch seed the initial weights, ``gen`` the diffusion noise and steps
        rng = np.random.default_rng(o.seed)
        torch.manual_seed(o.seed)
        gen = torch.Generator(device).manual_seed(o.seed)

        data: PolicySamples = build_samples(demos, o.horizon, o.n_obs_steps)
        normalizer = PoseNormalizer.fit(np.concatenate([data.obs.reshape(-1, POSE_DIM),
                                                        data.actions.reshape(-1, POSE_DIM)]))
        net = SpotNet.from_options(o).to(device)
        ema = EMA(net, o.ema_power, o.ema_max)
        opt = make_optimizer(net, o.lr, o.progress_lr_scale, o.betas, o.weight_decay)
        from diffusers.optimization import get_cosine_schedule_with_warmup

        curve, last_loss = train_loop(
            net, ema, opt, get_cosine_schedule_with_warmup(opt, o.warmup_steps, o.train_steps),
            train_scheduler(o), batches(data, o.batch_size, rng, o.aug_rot_deg, o.aug_trans), normalizer,
            steps=o.train_steps, progress_weight=o.progress_weight, generator=gen, device=device,
            progress_bar=o.progress_bar,
        )
        metrics = {
            "final_loss": curve[-1][1] if curve else last_loss,
            "train_seconds": time.perf_counter() - t0,
            "n_samples": len(data),
            "n_demos": len(demos),
            "loss_curve": curve,
        }
        checkpoint.save(out_path, o, ema.model, normalizer, {k: v for k, v in metrics.items() if k != "loss_curve"})
        return metrics

    def load(self, path: str) -> "SpotRunner":
        """A runner with the checkpoint's options (they win over this plugin's), on this plugin's
        device and thread count."""
        # batch-1 inference gains nothing from threads, and oversubscribed OpenMP threads on a busy
        # machine make each call many times slower: the runner's process keeps num_threads
        import torch

        from plugins.policy.runner import SpotRunner

        if self.opts.num_threads > 0:
            torch.set_num_threads(self.opts.num_threads)
        return SpotRunner.from_checkpoint(path, device=self._device())
