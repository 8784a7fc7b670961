"""The SPOT checkpoint: one ``torch.save`` file of plain tensors and values (loadable with
``torch.load(weights_only=True)``)::

    format       "marionette.policy.spot/1"
    config       the options it was trained with (``SpotOptions`` as a plain dict)
    normalizer   PoseNormalizer.state_dict()
    state_dict   the EMA weights of the SpotNet, each convolution's kernel cut to ``taps``
    taps         per convolution weight, the kernel taps ``[lo, hi)`` that meet data at the trained horizon
    metrics      the training metrics (without the loss curve)

At horizon 4 the U-Net's deeper levels run at lengths 2 and 1, where most of a kernel-5 convolution's
taps see only zero padding: they never touch an output at that horizon, and left out they are 55% of
the weights (48 -> 22 MB). Loaded, they are zeros, so the checkpoint is for its own horizon only.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from plugins.policy.net import POSE_DIM, SpotNet
from plugins.policy.normalizer import PoseNormalizer
from plugins.policy.options import SpotOptions
from plugins.policy.unet1d import ShortConv1d
from registry.files import atomic_path
from registry.options import ConfigError, as_dict, parse, plain

CHECKPOINT_FORMAT = "marionette.policy.spot/2"
READABLE = (CHECKPOINT_FORMAT, "marionette.policy.spot/1")  # /1: every tap kept


@dataclass
class SpotCheckpoint:
    opts: SpotOptions
    net: SpotNet  # with the saved (EMA) weights, on the CPU
    normalizer: PoseNormalizer
    metrics: dict


def save(path: str, opts: SpotOptions, net: SpotNet, normalizer: PoseNormalizer, metrics: dict) -> None:
    """Write the checkpoint atomically: ``path`` appears only once it is complete."""
    taps = live_taps(net, opts.horizon, opts.n_obs_steps)
    state = {k: v.detach().cpu() for k, v in net.state_dict().items()}
    for k, (lo, hi) in taps.items():
        state[k] = state[k][:, :, lo:hi].clone()  # a copy: a saved view would keep the whole kernel
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "config": plain(as_dict(opts)),
        "normalizer": normalizer.state_dict(),
        "state_dict": state,
        "taps": {k: list(v) for k, v in taps.items()},
        "metrics": dict(metrics),
    }
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def load(path: str) -> SpotCheckpoint:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") not in READABLE:
        raise ValueError(f"{path}: not a SPOT checkpoint (format {ckpt.get('format')!r})")
    try:
        opts = parse(SpotOptions, ckpt["config"], "config")
    except ConfigError as e:
        raise ValueError(f"{path}: bad config in the checkpoint: {e}") from None
    net = SpotNet.from_options(opts)
    state = dict(ckpt["state_dict"])
    for k, (lo, hi) in ckpt.get("taps", {}).items():
        full = torch.zeros_like(net.state_dict()[k])
        full[:, :, lo:hi] = state[k]
        state[k] = full
    net.load_state_dict(state)
    return SpotCheckpoint(opts, net, PoseNormalizer.from_state_dict(ckpt["normalizer"]), ckpt.get("metrics", {}))


def live_taps(net: SpotNet, horizon: int, n_obs_steps: int) -> dict[str, tuple[int, int]]:
    """Per convolution weight whose kernel has taps that meet only padding at ``horizon``: the taps
    ``(lo, hi)`` that meet data, from the lengths one forward pass at that horizon gives each layer."""
    convs = {name: m for name, m in net.named_modules() if isinstance(m, ShortConv1d)}
    seen: dict[str, list[int]] = {}
    hooks = [m.register_forward_pre_hook(lambda m, args, name=name: seen.setdefault(name, []).append(
        int(args[0].shape[-1]))) for name, m in convs.items()]
    try:
        device = next(net.parameters()).device
        with torch.no_grad():
            feat = net.encode(torch.zeros(1, n_obs_steps, POSE_DIM, device=device))
            net.denoise(torch.zeros(1, horizon, POSE_DIM, device=device), 0, feat)
    finally:
        for h in hooks:
            h.remove()
    taps = {}
    for name, lengths in seen.items():
        spans = [convs[name].taps(n) for n in lengths]
        lo, hi = min(s[0] for s in spans), max(s[1] for s in spans)
        if (lo, hi) != (0, convs[name].kernel_size[0]):
            taps[f"{name}.weight"] = (lo, hi)
    return taps
