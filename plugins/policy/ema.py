"""Exponential moving average of a network's weights (the weights SPOT runs with)."""
from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    """Exponential moving average of weights with Diffusion Policy's warm-up:
    ``decay = 1 - (1 + step) ** -power``, clamped to ``[0, max_value]`` (0 at the first update).
    Buffers are copied, not averaged."""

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
