"""A 1-D conditional U-Net with FiLM conditioning, the denoiser of Diffusion Policy and SPOT.

It denoises a short action sequence ``B x H x C`` (horizon H, C = 7 pose numbers), conditioned on a
global vector (the encoded observation) joined with a sinusoidal embedding of the diffusion step. Every
residual block turns that condition into a per-channel scale and bias (FiLM) applied after its first
convolution.

Temporal resolution halves after every level but the last (H = 4 with three levels: 4 -> 2 -> 1) and
doubles back on the way up; a horizon that is not a multiple of ``2 ** (levels - 1)`` is padded at the
end (repeating the last step) and cropped after.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


class SinusoidalPosEmb(nn.Module):
    """Transformer-style sinusoidal embedding of a (diffusion step) scalar, ``B -> B x dim``."""

    def __init__(self, dim: int):
        super().__init__()
        half = dim // 2
        freqs = torch.exp(torch.arange(half, dtype=torch.float32) * (-math.log(10000.0) / (half - 1)))
        self.register_buffer("freqs", freqs, persistent=False)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        arg = t.float()[:, None] * self.freqs[None, :]
        return torch.cat([arg.sin(), arg.cos()], dim=-1)


class ShortConv1d(nn.Conv1d):
    """A "same" Conv1d that knows a length-1 input only meets the kernel's centre tap.

    The deepest levels of a short horizon run at length 1 (H = 4: 4 -> 2 -> 1), where a kernel-5
    convolution multiplies four of its five taps by zero padding. There the layer is a matrix product
    with the centre tap: the same output (and gradients), at a fraction of the cost."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int):
        super().__init__(c_in, c_out, kernel_size, padding=kernel_size // 2)
        self._centre_cache: tuple | None = None

    def _centre(self) -> torch.Tensor:
        w = self.weight
        if torch.is_grad_enabled():
            return w[..., self.kernel_size[0] // 2]
        key = (w.data_ptr(), w._version, w.device, w.dtype)
        if self._centre_cache is None or self._centre_cache[0] != key:
            self._centre_cache = (key, w[..., self.kernel_size[0] // 2].contiguous())
        return self._centre_cache[1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] == 1:
            return F.linear(x[..., 0], self._centre(), self.bias).unsqueeze(-1)
        return super().forward(x)


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish, length preserved."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int = 8):
        super().__init__(
            ShortConv1d(c_in, c_out, kernel_size),
            nn.GroupNorm(_groups(c_out, n_groups), c_out),
            nn.Mish(),
        )


def _groups(channels: int, n_groups: int) -> int:
    g = min(n_groups, channels)
    while channels % g:
        g -= 1
    return g


class FiLMResBlock1D(nn.Module):
    """Two conv blocks; the condition scales and shifts the channels between them; 1x1 residual."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, n_groups: int = 8):
        super().__init__()
        self.block0 = Conv1dBlock(c_in, c_out, kernel_size, n_groups)
        self.block1 = Conv1dBlock(c_out, c_out, kernel_size, n_groups)
        self.cond_encoder = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = ShortConv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def film(self, cond: torch.Tensor) -> torch.Tensor:
        """B x cond_dim -> B x 2 c_out x 1 (scale, then bias)."""
        return self.cond_encoder(cond).unsqueeze(-1)

    def forward(self, x: torch.Tensor, film: torch.Tensor) -> torch.Tensor:
        scale, bias = film.chunk(2, dim=1)
        h = self.block0(x) * scale + bias
        return self.block1(h) + self.residual(x)


class ConditionalUnet1D(nn.Module):
    def __init__(
        self,
        input_dim: int,
        global_cond_dim: int,
        diffusion_step_embed_dim: int = 128,
        down_dims: tuple[int, ...] = (128, 256, 384),
        kernel_size: int = 5,
        n_groups: int = 8,
    ):
        super().__init__()
        d = diffusion_step_embed_dim
        self.step_encoder = nn.Sequential(
            SinusoidalPosEmb(d), nn.Linear(d, 4 * d), nn.Mish(), nn.Linear(4 * d, d)
        )
        cond_dim = d + global_cond_dim
        dims = [input_dim, *down_dims]
        levels = list(zip(dims[:-1], dims[1:]))
        self.stride = 2 ** (len(levels) - 1)

        def block(a, b):
            return FiLMResBlock1D(a, b, cond_dim, kernel_size, n_groups)

        self.down = nn.ModuleList()
        for i, (a, b) in enumerate(levels):
            last = i == len(levels) - 1
            self.down.append(nn.ModuleList([
                block(a, b), block(b, b), nn.Identity() if last else nn.Conv1d(b, b, 3, 2, 1)
            ]))
        mid = down_dims[-1]
        self.mid = nn.ModuleList([block(mid, mid), block(mid, mid)])
        self.up = nn.ModuleList()
        for a, b in reversed(levels[1:]):
            self.up.append(nn.ModuleList([
                block(2 * b, a), block(a, a), nn.ConvTranspose1d(a, a, 4, 2, 1)
            ]))
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
            nn.Conv1d(down_dims[0], input_dim, 1),
        )
        self.blocks = [m for m in self.modules() if isinstance(m, FiLMResBlock1D)]  # network order

    def condition(self, timestep, global_cond: torch.Tensor) -> list[torch.Tensor]:
        """The FiLM parameters of every block for diffusion step(s) ``timestep`` and condition B x G.

        Split from ``denoise`` so a sampler can condition all its steps in one batched pass."""
        if not torch.is_tensor(timestep):
            timestep = torch.tensor([timestep], device=global_cond.device)
        timestep = timestep.reshape(-1).to(global_cond.device).expand(global_cond.shape[0])
        cond = torch.cat([self.step_encoder(timestep), global_cond], dim=-1)
        return [b.film(cond) for b in self.blocks]

    def denoise(self, sample: torch.Tensor, films: list[torch.Tensor]) -> torch.Tensor:
        """``sample`` B x H x C with FiLM parameters from ``condition`` -> B x H x C."""
        H = sample.shape[1]
        x = sample.transpose(1, 2)  # B x C x H
        pad = (-H) % self.stride
        if pad:
            x = F.pad(x, (0, pad), mode="replicate")
        films = iter(films)
        skips = []
        for res0, res1, downsample in self.down:
            x = res1(res0(x, next(films)), next(films))
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = res(x, next(films))
        for res0, res1, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(res1(res0(x, next(films)), next(films)))
        x = self.final(x)
        return x[..., :H].transpose(1, 2)

    def forward(self, sample: torch.Tensor, timestep, global_cond: torch.Tensor) -> torch.Tensor:
        """``sample`` B x H x C, ``timestep`` int or B, ``global_cond`` B x G -> B x H x C."""
        return self.denoise(sample, self.condition(timestep, global_cond))
