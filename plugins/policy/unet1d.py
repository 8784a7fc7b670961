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


class _Matmul:
    """A convolution of the U-Net's short sequences computed as one matrix product of the input's sliding
    windows (``unfold``) with a matrix made of the weight's taps.

    At batch 1 and lengths 4, 2 and 1 (H = 4) the convolution kernels' own overhead was most of a policy
    step, and at the deepest levels most of a kernel-5 convolution's taps meet only zero padding. The
    product gives the same output and gradients (``tests/policy/test_dataset.py``), several times faster
    on CPU; at inference the matrix is built once per input length and kept."""

    def matrix(self, length: int) -> torch.Tensor:
        if torch.is_grad_enabled():
            return self.build_matrix(length)
        w = self.weight
        key = (w.data_ptr(), w._version, w.device, w.dtype)
        cache = self.__dict__.setdefault("_matrix_cache", {})
        hit = cache.get(length)
        # a trace sees other pointers and versions: compiling fills the cache just before it
        if hit is None or (hit[0] != key and not torch.jit.is_tracing()):
            hit = cache[length] = (key, self.build_matrix(length).contiguous())
        return hit[1]


class ShortConv1d(_Matmul, nn.Conv1d):
    """A "same" Conv1d: windows of the taps that meet data at this length times those taps' weights.

    ``keep_taps`` drops the taps a layer's length never reaches from its weight (they would only ever
    multiply padding): ``weight[:, :, j]`` is then tap ``first_tap + j``."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int):
        super().__init__(c_in, c_out, kernel_size, padding=kernel_size // 2)
        self.first_tap = 0

    def taps(self, length: int) -> tuple[int, int]:
        """The kernel taps ``lo:hi`` that meet the input at this length (the others see padding only)."""
        k = self.kernel_size[0]
        c = k // 2
        return max(0, c - length + 1), min(k, c + length)

    def keep_taps(self, lo: int, hi: int) -> None:
        self.weight = nn.Parameter(self.weight.detach()[:, :, lo:hi].clone())
        self.first_tap = lo
        self.__dict__.pop("_matrix_cache", None)

    def build_matrix(self, length: int) -> torch.Tensor:
        """(taps * C_in) x C_out, tap-major."""
        lo, hi = self.taps(length)
        lo, hi = lo - self.first_tap, hi - self.first_tap
        if lo < 0 or hi > self.weight.shape[-1]:
            raise ValueError(f"a layer trimmed to taps {self.first_tap}:{self.first_tap + self.weight.shape[-1]} "
                             f"got length {length}: the net runs at the horizon it was built for only")
        return self.weight[:, :, lo:hi].permute(2, 1, 0).reshape(-1, self.out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, L = x.shape[0], int(x.shape[-1])  # an int: under a trace the size is a tensor
        lo, hi = self.taps(L)
        pad = self.kernel_size[0] // 2 - lo
        return _apply(F.pad(x, (pad, pad)).unfold(2, hi - lo, 1), self.matrix(L), self.bias, B)


class Downsample1d(_Matmul, nn.Conv1d):
    """Halves the length: kernel 3, stride 2, padding 1."""

    def __init__(self, channels: int):
        super().__init__(channels, channels, 3, 2, 1)

    def build_matrix(self, length: int) -> torch.Tensor:
        return self.weight.permute(2, 1, 0).reshape(-1, self.out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _apply(F.pad(x, (1, 1)).unfold(2, 3, 2), self.matrix(int(x.shape[-1])), self.bias, x.shape[0])


class Upsample1d(_Matmul, nn.ConvTranspose1d):
    """Doubles the length: transposed kernel 4, stride 2, padding 1. Output ``2m`` is ``x[m] W1 + x[m-1] W3``
    and output ``2m + 1`` is ``x[m] W2 + x[m+1] W0``: one product of the windows ``x[m-1 : m+2]`` with a
    matrix of six weight blocks gives both."""

    def __init__(self, channels: int):
        super().__init__(channels, channels, 4, 2, 1)

    def build_matrix(self, length: int) -> torch.Tensor:
        w = self.weight  # C_in x C_out x 4
        zero = torch.zeros_like(w[:, :, 0])
        rows = [torch.cat([w[:, :, 3], zero], 1),  # x[m-1]: even outputs only
                torch.cat([w[:, :, 1], w[:, :, 2]], 1),  # x[m]
                torch.cat([zero, w[:, :, 0]], 1)]  # x[m+1]: odd outputs only
        return torch.cat(rows, 0)  # 3 C_in x 2 C_out

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, L = x.shape[0], int(x.shape[-1])
        windows = F.pad(x, (1, 1)).unfold(2, 3, 1).permute(0, 2, 3, 1).reshape(B * L, -1)
        y = torch.addmm(self.bias.repeat(2), windows, self.matrix(L))  # B L x (2 C_out)
        return y.reshape(B, 2 * L, -1).transpose(1, 2)


def _apply(windows: torch.Tensor, matrix: torch.Tensor, bias: torch.Tensor, batch: int) -> torch.Tensor:
    """``windows`` B x C x L x taps (from ``unfold``) times the tap-major matrix, plus the bias -> B x C_out x L."""
    L = windows.shape[2]
    y = torch.addmm(bias, windows.permute(0, 2, 3, 1).reshape(batch * L, -1), matrix)
    return y.reshape(batch, L, -1).transpose(1, 2)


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
        blocks_per_level: int = 2,
        horizon: int | None = None,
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

        def blocks(a, b):  # the first block changes the width, the others keep it
            return nn.ModuleList([block(a, b)] + [block(b, b) for _ in range(blocks_per_level - 1)])

        self.down = nn.ModuleList()
        self.downsample = nn.ModuleList()
        for i, (a, b) in enumerate(levels):
            self.down.append(blocks(a, b))
            self.downsample.append(nn.Identity() if i == len(levels) - 1 else Downsample1d(b))
        mid = down_dims[-1]
        self.mid = blocks(mid, mid)
        self.up = nn.ModuleList()
        self.upsample = nn.ModuleList()
        for a, b in reversed(levels[1:]):
            self.up.append(blocks(2 * b, a))
            self.upsample.append(Upsample1d(a))
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
            ShortConv1d(down_dims[0], input_dim, 1),
        )
        self.blocks = [m for m in self.modules() if isinstance(m, FiLMResBlock1D)]  # network order
        if horizon is not None:
            self.keep_live_taps(horizon, input_dim, global_cond_dim)

    def keep_live_taps(self, horizon: int, input_dim: int, global_cond_dim: int) -> None:
        """Drop every kernel tap that meets only padding at ``horizon``, after the weights were drawn
        (so they are drawn as for the whole kernel). At H = 4 the deeper levels run at lengths 2 and 1,
        and the dropped taps are 57% of the weights: they never touch an output, but the optimiser and
        the EMA would update them every step and the checkpoint would keep them."""
        seen = self.layer_inputs((ShortConv1d,), horizon, input_dim, global_cond_dim)
        for m, inputs in seen.items():
            spans = [m.taps(length) for _, length in inputs]
            lo, hi = min(a for a, _ in spans), max(b for _, b in spans)
            if (lo, hi) != (0, m.kernel_size[0]):
                m.keep_taps(lo, hi)

    def layer_inputs(self, types: tuple[type, ...], horizon: int, input_dim: int,
                     global_cond_dim: int) -> dict[nn.Module, list[tuple[int, int]]]:
        """The (channels, length) of every input each layer of ``types`` gets in one batch-1 pass at
        ``horizon``, in call order (a forward pre-hook notes them; the pass is run on zeros)."""
        seen: dict[nn.Module, list[tuple[int, int]]] = {}

        def note(m, args):  # returns None: the call goes on unchanged
            seen.setdefault(m, []).append((int(args[0].shape[1]), int(args[0].shape[-1])))

        hooks = [m.register_forward_pre_hook(note) for m in self.modules() if isinstance(m, types)]
        try:
            with torch.no_grad():
                self(torch.zeros(1, horizon, input_dim), 0, torch.zeros(1, global_cond_dim))
        finally:
            for h in hooks:
                h.remove()
        return seen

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
        for level, downsample in zip(self.down, self.downsample):
            for res in level:
                x = res(x, next(films))
            skips.append(x)
            x = downsample(x)
        for res in self.mid:
            x = res(x, next(films))
        for level, upsample in zip(self.up, self.upsample):
            x = torch.cat([x, skips.pop()], dim=1)
            for res in level:
                x = res(x, next(films))
            x = upsample(x)
        x = self.final(x)
        return x[..., :H].transpose(1, 2)

    def forward(self, sample: torch.Tensor, timestep, global_cond: torch.Tensor) -> torch.Tensor:
        """``sample`` B x H x C, ``timestep`` int or B, ``global_cond`` B x G -> B x H x C."""
        return self.denoise(sample, self.condition(timestep, global_cond))
