"""video=wan: Wan2.2 image-to-video (the seed's Section 3.2.2) through diffusers' ``WanImageToVideoPipeline``.

Each video starts from the captured RGB image of its initial scene and follows the prompter's extended
prompt (Figure 3.2). The seed's settings: the 14B I2V model (a mixture of two experts, high and low
noise) at 480P, 16 fps, Wan's default negative prompt. 81 frames (five seconds at 16 fps, the seed's
"fixed five-second video duration"), 40 steps and guidance 3.5 for both experts are Wan2.2's own
defaults for this model. The seed ran it in FP8 on one 24 GB card; here it runs in bfloat16 (``dtype``),
with ``cpu_offload`` for cards too small to hold both experts.

The pipeline needs ``accelerate`` (to load Wan's transformer) and ``ftfy`` (its prompt cleaning).
"""
from __future__ import annotations

import importlib.util
import re
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from plugins.common.hf import cached_snapshot, looks_like_path
from registry.artifacts import Capture, Prompts, Video
from registry.contracts import VideoPlugin
from registry.options import InputError, check

# Wan's default negative prompt (``sample_neg_prompt`` of its configs), the one the seed adopts
WAN_NEGATIVE_PROMPT = (
    "色调艳丽，过曝，静态，细节模糊不清，字幕，风格，作品，画作，画面，静止，整体发灰，最差质量，低质量，JPEG压缩残留，丑陋的，"
    "残缺的，多余的手指，画得不好的手部，画得不好的脸部，畸形的，毁容的，形态畸形的肢体，手指融合，静止不动的画面，杂乱的背景，"
    "三条腿，背景人很多，倒着走"
)
TEMPORAL = 4  # Wan's VAE compresses time by 4: a video has 4k + 1 frames


class VideoError(InputError):
    """The model's output cannot be used (wrong count, not finite); one line naming the scene."""


def weights_dir(model: str) -> Path:
    """The local folder of ``model`` (a diffusers pipeline folder, or a hub id already in the local
    Hugging Face cache), or InputError with one line saying how to get it. Never downloads."""
    path = Path(model).expanduser()
    if path.exists() or looks_like_path(model):  # meant as a folder
        if not (path / "model_index.json").is_file():
            raise InputError(f"video.model: no diffusers pipeline at '{model}' (no model_index.json); "
                             "set it to a Wan I2V folder or hub id, e.g. 'hf download "
                             "Wan-AI/Wan2.2-I2V-A14B-Diffusers --local-dir <folder>'")
        return path
    path = cached_snapshot(model)
    if path is None or not (path / "model_index.json").is_file():
        raise InputError(f"video.model: '{model}' is not in the local Hugging Face cache; fetch it with "
                         f"'hf download {model}' or set video.model to a local folder")
    return path


def missing_parts(folder: Path) -> list[str]:
    """Components model_index.json names whose subfolders are absent (a partial download)."""
    import json

    index = json.loads((folder / "model_index.json").read_text())
    return sorted(k for k, v in index.items()
                  if isinstance(v, list) and v and v[0] is not None and not (folder / k).is_dir())


def generation_size(height: int, width: int, max_area: int, multiple: int) -> tuple[int, int]:
    """(h, w) for the pipeline: the capture's aspect within ``max_area`` pixels, each side the nearest
    multiple of ``multiple`` (the VAE's stride times the patch size); frames are resized back after."""
    scale = min(1.0, float(np.sqrt(max_area / (height * width))))
    return tuple(max(multiple, int(round(s * scale / multiple)) * multiple) for s in (height, width))


def checked_frames(frames: np.ndarray, n: int, height: int, width: int, where: str) -> np.ndarray:
    """The pipeline's float frames in [0, 1] (1 x T x h x w x 3) as T x height x width x 3 uint8."""
    import cv2

    frames = np.asarray(frames)
    frames = frames[0] if frames.ndim == 5 else frames
    if frames.ndim != 4 or frames.shape[0] != n or frames.shape[-1] != 3:
        raise VideoError(f"{where}: expected {n} RGB frames, the model gave an array of shape {frames.shape}")
    if not np.isfinite(frames).all():
        raise VideoError(f"{where}: the model gave non-finite frames (try video.dtype=float32)")
    u8 = np.round(np.clip(frames, 0.0, 1.0) * 255.0).astype(np.uint8)
    if u8.shape[1:3] != (height, width):
        u8 = np.stack([cv2.resize(f, (width, height), interpolation=cv2.INTER_LINEAR) for f in u8])
    assert u8.shape == (n, height, width, 3) and u8.dtype == np.uint8
    return u8


class WanVideo(VideoPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        model: str = "Wan-AI/Wan2.2-I2V-A14B-Diffusers"  # hub id (already in the local cache) or folder
        device: str = "auto"  # auto: cuda if there is one, else cpu
        dtype: str = "auto"  # auto: bfloat16 on cuda, float32 on cpu (the VAE always in float32)
        cpu_offload: bool = False  # keep only the running component on the GPU (slower, far less memory)
        num_frames: int = 81
        fps: float = 16.0
        steps: int = 40
        guidance: float = 3.5  # the high-noise expert's
        guidance_2: float | None = None  # the low-noise expert's; null: the same
        negative_prompt: str = WAN_NEGATIVE_PROMPT
        max_area: int = 399360  # 480P (832 x 480): larger captures are generated smaller, resized back

        def __post_init__(self):
            check(bool(self.model.strip()), "model", "must name a hub id or a folder")
            check(self.device == "auto" or re.match(r"^(cpu|cuda(:\d+)?|mps)$", self.device) is not None,
                  "device", f"must be auto, cpu, cuda, cuda:N or mps, got '{self.device}'")
            check(self.dtype in ("auto", "bfloat16", "float16", "float32"), "dtype",
                  f"must be auto, bfloat16, float16 or float32, got '{self.dtype}'")
            check(self.num_frames >= 1 and (self.num_frames - 1) % TEMPORAL == 0, "num_frames",
                  f"must be 4k + 1 (Wan's VAE compresses time by 4), e.g. 81, got {self.num_frames}")
            check(self.fps > 0, "fps", f"must be > 0, got {self.fps}")
            check(self.steps >= 1, "steps", f"must be >= 1, got {self.steps}")
            for k in ("guidance", "guidance_2"):
                v = getattr(self, k)
                check(v is None or v >= 0, k, f"must be >= 0, got {v}")
            check(self.max_area >= 256, "max_area", f"must be >= 256 pixels, got {self.max_area}")

    def __init__(self, **options):
        super().__init__(**options)
        self._pipe = None
        self._lock = threading.Lock()  # one model in memory and one video at a time, whatever the workers

    def preflight(self) -> None:
        for package in ("accelerate", "ftfy"):
            if importlib.util.find_spec(package) is None:
                raise InputError(f"video=wan: diffusers needs the '{package}' package to run Wan "
                                 f"(pip install {package})")
        folder = weights_dir(self.opts.model)
        missing = missing_parts(folder)
        if missing:
            raise InputError(f"video.model: '{self.opts.model}' lacks {', '.join(missing)} (a partial "
                             "download?); fetch it again")
        if self.opts.device.startswith("cuda"):
            import torch

            if not torch.cuda.is_available():
                raise InputError(f"video.device: '{self.opts.device}' asked for, but torch sees no CUDA device")

    def device(self) -> str:
        import torch

        if self.opts.device != "auto":
            return self.opts.device
        return "cuda" if torch.cuda.is_available() else "cpu"

    def pipeline(self):
        """The pipeline, loaded once (the first video pays for it)."""
        if self._pipe is None:
            import torch
            from diffusers import AutoencoderKLWan, WanImageToVideoPipeline

            device = self.device()
            name = self.opts.dtype
            if name == "auto":
                name = "bfloat16" if device.startswith("cuda") else "float32"
            folder = str(weights_dir(self.opts.model))
            # diffusers' advice for Wan: the VAE in float32 (decoding quality), the rest in the chosen dtype
            vae = AutoencoderKLWan.from_pretrained(folder, subfolder="vae", dtype=torch.float32)
            pipe = WanImageToVideoPipeline.from_pretrained(folder, vae=vae, dtype=getattr(torch, name))
            if self.opts.cpu_offload:
                pipe.enable_model_cpu_offload(device=device)
            else:
                pipe.to(device)
            pipe.set_progress_bar_config(disable=True)
            self._pipe = pipe
        return self._pipe

    def generate(self, capture: Capture, scene: int, prompts: Prompts, task: dict, seed: int) -> Video:
        import torch
        from PIL import Image

        o = self.opts
        where = f"video=wan (scene {scene})"
        if not prompts.extended or not prompts.extended.strip():
            raise InputError(f"{where}: the extended prompt is empty")
        rgb = capture.scenes[scene].rgb
        H, W = rgb.shape[:2]
        with self._lock:
            pipe = self.pipeline()
            denoiser = pipe.transformer if pipe.transformer is not None else pipe.transformer_2
            patch = denoiser.config.patch_size
            h, w = generation_size(H, W, o.max_area, pipe.vae_scale_factor_spatial * patch[1])
            image = Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).resize((w, h), Image.BICUBIC)
            out = pipe(
                image=image, prompt=prompts.extended, negative_prompt=o.negative_prompt, height=h, width=w,
                num_frames=o.num_frames, num_inference_steps=o.steps, guidance_scale=o.guidance,
                # the low-noise expert's guidance only where the model has one (Wan2.1 has not)
                **({"guidance_scale_2": o.guidance_2} if pipe.config.boundary_ratio is not None else {}),
                # a CPU generator: the same noise for a seed on any device
                generator=torch.Generator("cpu").manual_seed(int(seed)), output_type="np",
            )
        frames = checked_frames(out.frames, o.num_frames, H, W, where)
        return Video(frames=frames, fps=o.fps, scene=int(scene))
