"""The SPOT checkpoint: one ``torch.save`` file of plain tensors and values (loadable with
``torch.load(weights_only=True)``)::

    format       "marionette.policy.spot/2"
    config       the options it was trained with (``SpotOptions`` as a plain dict)
    normalizer   PoseNormalizer.state_dict()
    state_dict   the EMA weights of the SpotNet (built for its horizon: without the kernel taps it never reaches)
    metrics      the training metrics (without the loss curve)
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from plugins.policy.net import SpotNet
from plugins.policy.normalizer import PoseNormalizer
from plugins.policy.options import SpotOptions
from registry.files import atomic_path
from registry.options import ConfigError, as_dict, parse, plain

CHECKPOINT_FORMAT = "marionette.policy.spot/2"  # /1 kept every kernel tap


@dataclass
class SpotCheckpoint:
    opts: SpotOptions
    net: SpotNet  # with the saved (EMA) weights, on the CPU
    normalizer: PoseNormalizer
    metrics: dict


def save(path: str, opts: SpotOptions, net: SpotNet, normalizer: PoseNormalizer, metrics: dict) -> None:
    """Write the checkpoint atomically: ``path`` appears only once it is complete."""
    ckpt = {
        "format": CHECKPOINT_FORMAT,
        "config": plain(as_dict(opts)),
        "normalizer": normalizer.state_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
        "metrics": dict(metrics),
    }
    with atomic_path(path) as tmp:
        torch.save(ckpt, tmp)


def load(path: str) -> SpotCheckpoint:
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    if ckpt.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path}: not a SPOT checkpoint (format {ckpt.get('format')!r})")
    try:
        opts = parse(SpotOptions, ckpt["config"], "config")
    except ConfigError as e:
        raise ValueError(f"{path}: bad config in the checkpoint: {e}") from None
    net = SpotNet.from_options(opts)
    net.load_state_dict(ckpt["state_dict"])
    return SpotCheckpoint(opts, net, PoseNormalizer.from_state_dict(ckpt["normalizer"]), ckpt.get("metrics", {}))
