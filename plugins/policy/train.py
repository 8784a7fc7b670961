"""SPOT's training loop: DDPM on the normalised action sequence (the clean sample is predicted) plus
the progress head, with an EMA of the weights for inference.

Loss: MSE(translation) + MSE(quaternion) + ``progress_weight`` * BCE(progress). The loop takes its
collaborators built (network, EMA, optimiser, learning-rate schedule, noise scheduler, a batch stream,
the normaliser, the torch generator of the diffusion noise); ``SpotPolicy.train`` builds them.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np
import torch
import torch.nn.functional as F
from tqdm.auto import tqdm

from plugins.policy.ema import EMA
from plugins.policy.net import SpotNet
from plugins.policy.normalizer import PoseNormalizer

LOG_EVERY = 50  # steps per point of the loss curve (the mean loss over those steps)


def make_optimizer(net: SpotNet, lr: float, progress_lr_scale: float, betas, weight_decay: float
                   ) -> torch.optim.Optimizer:
    """AdamW; the progress head learns at ``lr * progress_lr_scale``, everything else at ``lr``."""
    head = list(net.progress_head.parameters())
    ids = {id(p) for p in head}
    groups = [
        {"params": [p for p in net.parameters() if id(p) not in ids], "lr": lr},
        {"params": head, "lr": lr * progress_lr_scale},
    ]
    kw = dict(betas=tuple(betas), weight_decay=weight_decay)
    try:  # the fused kernel is several times faster on CPU too; the same update rule
        return torch.optim.AdamW(groups, fused=True, **kw)
    except (RuntimeError, TypeError):
        return torch.optim.AdamW(groups, **kw)


def spot_loss(net: SpotNet, noise_scheduler, obs_n: torch.Tensor, act_n: torch.Tensor,
              progress: torch.Tensor, noise: torch.Tensor, t: torch.Tensor, progress_weight: float
              ) -> torch.Tensor:
    """The loss of one batch: ``act_n`` noised to steps ``t`` by ``noise``, denoised given the encoded
    ``obs_n``; the progress head judged on the same features."""
    feat = net.encode(obs_n)
    pred = net.denoise(noise_scheduler.add_noise(act_n, noise, t), t, feat)
    return (
        F.mse_loss(pred[..., :3], act_n[..., :3])
        + F.mse_loss(pred[..., 3:], act_n[..., 3:])
        + progress_weight * F.binary_cross_entropy_with_logits(net.progress_logit(feat), progress)
    )


def train_loop(
    net: SpotNet,
    ema: EMA,
    optimizer: torch.optim.Optimizer,
    lr_schedule,
    noise_scheduler,
    batches: Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]],
    normalizer: PoseNormalizer,
    *,
    steps: int,
    progress_weight: float,
    generator: torch.Generator,
    device: torch.device,
    progress_bar: bool = True,
) -> tuple[list[tuple[int, float]], float]:
    """``steps`` optimiser steps on ``(obs, actions, progress)`` batches; the EMA follows every step.
    Returns the loss curve (``(step, mean loss)`` every ``LOG_EVERY`` steps and at the end) and the
    last step's loss."""
    num_train_timesteps = noise_scheduler.config.num_train_timesteps
    curve, window, loss_val = [], [], float("nan")
    bar = tqdm(range(steps), desc="spot", disable=not progress_bar, mininterval=1.0, leave=False)
    net.train()
    for step, (obs, act, progress) in zip(bar, batches):
        obs_n = torch.as_tensor(normalizer.normalize(obs), dtype=torch.float32, device=device)
        act_n = torch.as_tensor(normalizer.normalize(act), dtype=torch.float32, device=device)
        progress_t = torch.as_tensor(progress, dtype=torch.float32, device=device)
        noise = torch.randn(act_n.shape, generator=generator, device=device)
        t = torch.randint(0, num_train_timesteps, (len(obs),), generator=generator, device=device)
        loss = spot_loss(net, noise_scheduler, obs_n, act_n, progress_t, noise, t, progress_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        lr_schedule.step()
        ema.update(net)

        loss_val = float(loss.detach())
        window.append(loss_val)
        if (step + 1) % LOG_EVERY == 0 or step + 1 == steps:
            curve.append((step + 1, float(np.mean(window))))
            window = []
            bar.set_postfix(loss=f"{curve[-1][1]:.4f}")
    bar.close()
    return curve, loss_val
