"""SPOT's network: an MLP pose encoder, the FiLM-conditioned 1-D U-Net denoiser (``unet1d``) and a
progress head with a sigmoid (applied by the caller), plus the diffusion schedulers it is trained and
sampled with (DDPM for training, DDIM at run time; the clean sample is predicted)."""
from __future__ import annotations

import torch
from torch import nn

from plugins.policy.options import SpotOptions
from plugins.policy.unet1d import ConditionalUnet1D

POSE_DIM = 7  # [x, y, z, qx, qy, qz, qw]


def mlp(dims: list[int], out_act: bool = True) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
        layers.append(nn.Linear(a, b))
        if out_act or i < len(dims) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class SpotNet(nn.Module):
    """Pose encoder (obs -> feature), denoiser (noisy actions | feature, step) and progress head."""

    def __init__(self, n_obs_steps: int = 1, encoder_dims=(64, 64), down_dims=(128, 256, 384),
                 kernel_size: int = 5, diffusion_step_embed_dim: int = 128, blocks_per_level: int = 2,
                 horizon: int | None = None):
        super().__init__()
        enc = [POSE_DIM * n_obs_steps, *encoder_dims]
        self.encoder = mlp(enc)
        feat = enc[-1]
        self.unet = ConditionalUnet1D(
            input_dim=POSE_DIM,
            global_cond_dim=feat,
            diffusion_step_embed_dim=diffusion_step_embed_dim,
            down_dims=tuple(down_dims),
            kernel_size=kernel_size,
            blocks_per_level=blocks_per_level,
            horizon=horizon,  # given: the kernel taps this horizon never reaches are left out
        )
        self.progress_head = mlp([feat, feat, 1], out_act=False)

    @classmethod
    def from_options(cls, opts: SpotOptions) -> "SpotNet":
        return cls(opts.n_obs_steps, opts.encoder_dims, opts.down_dims, opts.kernel_size,
                   opts.diffusion_step_embed_dim, opts.blocks_per_level, horizon=opts.horizon)

    def encode(self, obs_n: torch.Tensor) -> torch.Tensor:
        """B x n_obs x 7 normalised poses -> B x F."""
        return self.encoder(obs_n.flatten(1))

    def denoise(self, x: torch.Tensor, t, feat: torch.Tensor) -> torch.Tensor:
        return self.unet(x, t, feat)

    def progress_logit(self, feat: torch.Tensor) -> torch.Tensor:
        return self.progress_head(feat).squeeze(-1)


# ---------------------------------------------------------------------------------------------------
# schedulers
# ---------------------------------------------------------------------------------------------------
def _scheduler_kwargs(opts: SpotOptions) -> dict:
    return dict(
        num_train_timesteps=opts.num_train_timesteps,
        beta_schedule=opts.beta_schedule,
        clip_sample=opts.clip_sample,
        prediction_type=opts.prediction_type,
    )


def train_scheduler(opts: SpotOptions):
    from diffusers import DDPMScheduler

    return DDPMScheduler(**_scheduler_kwargs(opts), variance_type="fixed_small")


def inference_scheduler(opts: SpotOptions):
    from diffusers import DDIMScheduler

    s = DDIMScheduler(**_scheduler_kwargs(opts), set_alpha_to_one=True, steps_offset=0)
    s.set_timesteps(opts.num_inference_steps)
    return s
