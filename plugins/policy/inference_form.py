"""The U-Net's inference form: a copy of ``unet1d.ConditionalUnet1D`` for batch-1 use at one horizon, its
short layers as one dense product each (``for_inference``). The policy runner traces it; training keeps
the net's own layers (their gradients are the convolutions')."""
from __future__ import annotations

import copy

import torch
from torch import nn

from plugins.policy.unet1d import ConditionalUnet1D, Downsample1d, ShortConv1d, Upsample1d


class DenseLayer(nn.Module):
    """A linear layer of the U-Net at one input length as one product: the input flattened channel-major
    (``C_in * L``) times the dense matrix of everything the layer does at that length, found by running the
    layer (its bias zeroed) on the one-hot inputs, so each entry is one of its weights or zero, exactly.

    At lengths 1 and 2 it holds about the weights its taps do (a downsampling or upsampling layer fewer);
    it replaces the padding, window, permutation and reshaping steps of the window form by nothing."""

    def __init__(self, layer: nn.Module, c_in: int, length: int):
        super().__init__()
        with torch.no_grad():
            bias = layer(torch.zeros(1, c_in, length))  # the bias at every output position
            linear = copy.deepcopy(layer)
            linear.bias.zero_()
            probe = torch.eye(c_in * length).reshape(-1, c_in, length)
            matrix = linear(probe).reshape(c_in * length, -1)
        self.out_shape = tuple(bias.shape[1:])
        self.register_buffer("bias", bias.reshape(1, -1).clone())
        self.register_buffer("matrix", matrix.contiguous())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.addmm(self.bias, x.reshape(1, -1), self.matrix).view(1, *self.out_shape)


class PointwiseLayer(nn.Module):
    """A kernel-1 convolution (a residual's width change) as one product with the channels-by-length
    input: its dense form would repeat the weight once per position."""

    def __init__(self, layer: ShortConv1d):
        super().__init__()
        self.register_buffer("weight", layer.weight.detach()[:, :, 0].clone())  # C_out x C_in
        self.register_buffer("bias", layer.bias.detach()[:, None].clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.addmm(self.bias, self.weight, x[0]).unsqueeze(0)


def for_inference(unet: ConditionalUnet1D, horizon: int, input_dim: int, global_cond_dim: int,
                  growth: float = 1.4) -> ConditionalUnet1D:
    """A copy of ``unet`` for batch-1 use at ``horizon``: every convolution whose dense form at its length
    holds at most ``growth`` times its weights becomes a ``DenseLayer``, kernel-1 ones ``PointwiseLayer``s,
    the others (kernel 5 at length 4, where the dense form would hold 3.2 times the taps: more than the
    cache keeps) stay as they are. The same outputs to rounding (``tests/policy``)."""
    fast = copy.deepcopy(unet).eval().requires_grad_(False)
    seen = fast.layer_inputs((ShortConv1d, Downsample1d, Upsample1d), horizon, input_dim, global_cond_dim)
    swap: dict[nn.Module, nn.Module] = {}
    for m, [(c_in, length)] in seen.items():  # each layer runs once a pass
        if isinstance(m, ShortConv1d) and m.kernel_size[0] == 1:
            swap[m] = PointwiseLayer(m)
            continue
        l_out = length // 2 if isinstance(m, Downsample1d) else 2 * length if isinstance(m, Upsample1d) else length
        if c_in * length * m.out_channels * l_out <= growth * m.weight.numel():
            swap[m] = DenseLayer(m, c_in, length)
    for parent in list(fast.modules()):
        for name, child in list(parent.named_children()):
            if child in swap:
                setattr(parent, name, swap[child])
    return fast
