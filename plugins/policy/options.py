"""The options of the SPOT policy, declared once (``SpotPolicy.Options``): names, types, defaults and
range checks. The defaults are exactly what ``conf/policy/spot.yaml`` holds (a test checks the two
agree); a checkpoint stores these options as a plain dict and is read back through the same class.

In a module of its own so that the network, the trainer, the runner and the checkpoint reader can take
the options without importing the plugin class.
"""
from __future__ import annotations

from dataclasses import dataclass

from registry.options import check

BETA_SCHEDULES = ("linear", "scaled_linear", "squaredcos_cap_v2")  # both DDPM and DDIM know these


@dataclass(frozen=True)
class SpotOptions:
    # network
    horizon: int = 4                    # predicted future keyframe poses; the first is executed
    n_obs_steps: int = 1
    encoder_dims: tuple[int, ...] = (64, 64)       # MLP pose encoder (ReLU)
    down_dims: tuple[int, ...] = (128, 256, 384)   # 1-D conditional U-Net (FiLM)
    blocks_per_level: int = 2           # residual blocks per U-Net level: Diffusion Policy 2, SPOT 1
    kernel_size: int = 5
    diffusion_step_embed_dim: int = 128
    # diffusion
    num_train_timesteps: int = 100      # DDPM for training
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "sample"     # the network predicts the clean action sequence
    clip_sample: bool = True
    num_inference_steps: int = 10       # DDIM at run time
    # optimisation
    lr: float = 1.0e-4                  # AdamW
    betas: tuple[float, float] = (0.95, 0.999)
    weight_decay: float = 1.0e-6
    batch_size: int = 48
    warmup_steps: int = 500             # cosine schedule with warm-up
    train_steps: int = 1000
    ema_power: float = 0.75             # EMA with warm-up, used for inference
    ema_max: float = 0.9999
    progress_weight: float = 0.1        # loss = MSE(t) + MSE(q) + w * BCE(progress)
    progress_lr_scale: float = 20.0     # progress head's lr = lr x this (ours, not SPOT's)
    aug_rot_deg: float = 5.0            # pose noise on the observation
    aug_trans: float = 0.001
    # running
    seed: int = 0
    device: str = "cpu"
    num_threads: int = 1                # torch threads for rollouts (0: leave as is)
    train_threads: int = 0              # ... for training (0: num_threads); 2 beside another busy process is slower
    progress_bar: bool = True

    def __post_init__(self):
        for key in ("horizon", "n_obs_steps", "kernel_size", "blocks_per_level", "num_train_timesteps",
                    "num_inference_steps", "batch_size", "train_steps"):
            check(getattr(self, key) >= 1, key, f"must be >= 1, got {getattr(self, key)}")
        for key in ("warmup_steps", "num_threads", "train_threads", "seed"):
            check(getattr(self, key) >= 0, key, f"must be >= 0, got {getattr(self, key)}")
        for key in ("encoder_dims", "down_dims"):
            dims = getattr(self, key)
            check(len(dims) >= 1 and min(dims) >= 1, key, f"must be a non-empty list of sizes >= 1, got {list(dims)}")
        check(self.kernel_size % 2 == 1, "kernel_size", f"must be odd (a 'same' convolution), got {self.kernel_size}")
        d = self.diffusion_step_embed_dim
        check(d >= 4 and d % 2 == 0, "diffusion_step_embed_dim", f"must be even and >= 4, got {d}")
        check(self.beta_schedule in BETA_SCHEDULES, "beta_schedule",
              f"must be one of {', '.join(BETA_SCHEDULES)}, got {self.beta_schedule!r}")
        # the loss splits translation and quaternion of the clean sample
        check(self.prediction_type == "sample", "prediction_type",
              f"SPOT predicts the clean sample: must be 'sample', got {self.prediction_type!r}")
        check(self.num_inference_steps <= self.num_train_timesteps, "num_inference_steps",
              f"must be <= num_train_timesteps ({self.num_train_timesteps}), got {self.num_inference_steps}")
        check(self.lr > 0, "lr", f"must be > 0, got {self.lr}")
        check(all(0.0 <= b < 1.0 for b in self.betas), "betas", f"must be in [0, 1), got {list(self.betas)}")
        for key in ("weight_decay", "progress_weight", "aug_rot_deg", "aug_trans"):
            check(getattr(self, key) >= 0, key, f"must be >= 0, got {getattr(self, key)}")
        check(self.progress_lr_scale > 0, "progress_lr_scale", f"must be > 0, got {self.progress_lr_scale}")
        check(self.ema_power > 0, "ema_power", f"must be > 0, got {self.ema_power}")
        check(0.0 <= self.ema_max <= 1.0, "ema_max", f"must be in [0, 1], got {self.ema_max}")
        check(self.device == "cpu" or self.device == "cuda" or self.device.startswith("cuda:"), "device",
              f"must be 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")
