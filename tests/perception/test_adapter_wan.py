"""video=wan on a tiny random Wan2.2-style I2V pipeline (two experts, a boundary, no image encoder) built
offline and saved as a diffusers folder: the frames come back as the contract says, the inputs reach the
pipeline, and missing weights are one line at preflight."""
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from registry.artifacts import RGBD, Camera, Capture, Prompts, StereoPair
from registry.options import ConfigError, InputError
from registry.testing import check_contract, check_options

pytest.importorskip("transformers")
pytest.importorskip("accelerate")
pytest.importorskip("ftfy")

from plugins.video.wan import VideoError, WanVideo, checked_frames, generation_size, weights_dir  # noqa: E402

CONF = Path(__file__).resolve().parents[2] / "conf"
H, W = 28, 36  # not multiples of 16: generated at 32 x 32, resized back
WORDS = ["<pad>", "</s>", "<unk>"] + "a the red blue mug bowl sits on in table strings".split()


def tiny_tokenizer():
    """A word-level tokenizer (the real UMT5 one needs the hub): T5's special tokens, </s> appended."""
    from tokenizers import Tokenizer, models, pre_tokenizers, processors
    from transformers import PreTrainedTokenizerFast

    tk = Tokenizer(models.WordLevel({w: i for i, w in enumerate(WORDS)}, unk_token="<unk>"))
    tk.pre_tokenizer = pre_tokenizers.Whitespace()
    tk.post_processor = processors.TemplateProcessing(single="$A </s>", special_tokens=[("</s>", 1)])
    return PreTrainedTokenizerFast(tokenizer_object=tk, pad_token="<pad>", eos_token="</s>", unk_token="<unk>")


def tiny_transformer():
    from diffusers import WanTransformer3DModel

    return WanTransformer3DModel(patch_size=(1, 2, 2), num_attention_heads=2, attention_head_dim=12, in_channels=36,
                                 out_channels=16, text_dim=32, freq_dim=256, ffn_dim=32, num_layers=2,
                                 cross_attn_norm=True, qk_norm="rms_norm_across_heads", rope_max_seq_len=32)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    """Sizes as diffusers' own Wan2.2 I2V tests; saved and loaded back like real weights."""
    import torch
    from diffusers import AutoencoderKLWan, FlowMatchEulerDiscreteScheduler, WanImageToVideoPipeline
    from transformers import UMT5Config, UMT5EncoderModel

    torch.manual_seed(0)
    text_encoder = UMT5EncoderModel(UMT5Config(vocab_size=len(WORDS), d_model=32, d_kv=8, d_ff=32, num_layers=1,
                                               num_heads=4, relative_attention_num_buckets=8))
    vae = AutoencoderKLWan(base_dim=3, z_dim=16, dim_mult=[1, 1, 1, 1], num_res_blocks=1,
                           temperal_downsample=[False, True, True])
    pipe = WanImageToVideoPipeline(tokenizer=tiny_tokenizer(), text_encoder=text_encoder, vae=vae,
                                   scheduler=FlowMatchEulerDiscreteScheduler(shift=5.0),
                                   transformer=tiny_transformer(), transformer_2=tiny_transformer(),
                                   boundary_ratio=0.9)
    out = tmp_path_factory.mktemp("wan") / "tiny-wan"
    pipe.save_pretrained(out)
    return out


def capture(n_scenes=2) -> Capture:
    rng = np.random.default_rng(0)
    scenes = [RGBD(rgb=rng.integers(0, 256, (H, W, 3), dtype=np.uint8), depth=np.ones((H, W), np.float32))
              for _ in range(n_scenes)]
    K = np.array([[30.0, 0, W / 2], [0, 30.0, H / 2], [0, 0, 1]])
    return Capture(task="place", camera=Camera(K=K, width=W, height=H), scenes=scenes,
                   stereo=StereoPair(left=scenes[0].rgb, right=scenes[0].rgb, baseline=0.1))


PROMPTS = Prompts(base="Place the mug in the bowl", extended="a red mug sits on the table", grasp="red mug",
                  target="blue bowl")


class Spy:
    """Records what the plugin hands the pipeline, then lets it run."""

    def __init__(self, pipe):
        self.pipe, self.calls = pipe, []

    def __getattr__(self, name):
        return getattr(self.pipe, name)

    def __call__(self, **kwargs):
        self.calls.append(kwargs)
        return self.pipe(**kwargs)


@pytest.fixture(scope="module")
def wan(model_dir):
    plugin = WanVideo(model=str(model_dir), device="cpu", num_frames=5, steps=2, fps=16)
    plugin.preflight()
    plugin._pipe = Spy(plugin.pipeline())
    return plugin


def test_conforms():
    check_contract("video", WanVideo)
    check_options(WanVideo, CONF / "video" / "wan.yaml")


def test_video_has_the_captures_size_and_the_asked_frames(wan):
    cap = capture()
    v = wan.generate(cap, 1, PROMPTS, {}, seed=3)
    assert v.frames.shape == (5, H, W, 3) and v.frames.dtype == np.uint8
    assert v.fps == 16.0 and v.scene == 1 and v.truth is None
    call = wan._pipe.calls[-1]
    assert call["prompt"] == PROMPTS.extended and call["negative_prompt"] == WanVideo.Options().negative_prompt
    assert (call["height"], call["width"], call["num_frames"], call["num_inference_steps"]) == (32, 32, 5, 2)
    assert call["guidance_scale"] == 3.5 and call["guidance_scale_2"] is None  # the same for both experts
    # conditioned on scene 1's image (resized to the generation size)
    expected = Image.fromarray(cap.scenes[1].rgb).resize((32, 32), Image.BICUBIC)
    assert np.array_equal(np.asarray(call["image"]), np.asarray(expected))


def test_seed_decides_the_video(wan):
    cap = capture()
    a, b, c = (wan.generate(cap, 0, PROMPTS, {}, seed=s).frames for s in (7, 7, 8))
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_generation_size_rounds_to_the_pipelines_multiple_within_the_area():
    assert generation_size(480, 640, 399360, 16) == (480, 640)  # the sim capture, as is
    assert generation_size(376, 672, 399360, 16) == (384, 672)  # a ZED 2 at WVGA: rounded
    h, w = generation_size(720, 1280, 399360, 16)  # 720P: down to 480P's area, same aspect
    assert h * w <= 399360 * 1.05 and abs(w / h - 16 / 9) < 0.05 and h % 16 == w % 16 == 0


def test_empty_extended_prompt_is_one_line(wan):
    with pytest.raises(InputError, match="extended prompt is empty"):
        wan.generate(capture(), 0, Prompts(base="x", extended=" ", grasp="red mug", target="blue bowl"), {}, 0)


@pytest.mark.parametrize("model,says", [("{tmp}/no-such-folder", "no diffusers pipeline at"),
                                        ("./no-such-folder", "no diffusers pipeline at"),
                                        ("nobody-xyz/not-a-cached-model", "not in the local Hugging Face cache")])
def test_missing_weights_are_one_line_at_preflight(tmp_path, model, says):
    with pytest.raises(InputError) as e:
        WanVideo(model=model.format(tmp=tmp_path)).preflight()
    msg = str(e.value)
    assert msg.startswith("video.model: ") and says in msg and "\n" not in msg and "download" in msg
    assert e.value.__cause__ is None and e.value.__context__ is None  # no hub-client traceback attached


def test_partial_download_is_one_line(model_dir, tmp_path):
    import shutil

    partial = tmp_path / "partial"
    shutil.copytree(model_dir, partial, ignore=shutil.ignore_patterns("transformer_2"))
    with pytest.raises(InputError, match=r"^video.model: .* lacks transformer_2"):
        WanVideo(model=str(partial)).preflight()


def test_bad_frame_count_is_a_config_error():
    with pytest.raises(ConfigError, match="num_frames: must be 4k \\+ 1"):
        WanVideo(num_frames=80)


def test_a_hub_id_in_the_local_cache_is_found_without_the_network(model_dir, tmp_path, monkeypatch):
    import huggingface_hub.constants

    repo = tmp_path / "hub" / "models--someone--tiny-wan"
    (repo / "refs").mkdir(parents=True)
    (repo / "refs" / "main").write_text("0" * 40)
    (repo / "snapshots").mkdir()
    (repo / "snapshots" / ("0" * 40)).symlink_to(model_dir, target_is_directory=True)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    assert (weights_dir("someone/tiny-wan") / "model_index.json").is_file()
    WanVideo(model="someone/tiny-wan").preflight()


def test_frames_are_checked_on_the_way_out():
    ok = np.full((1, 5, 32, 32, 3), 0.5, np.float32)
    assert checked_frames(ok, 5, H, W, "w").shape == (5, H, W, 3)
    with pytest.raises(VideoError, match="expected 5 RGB frames"):
        checked_frames(ok[:, :4], 5, H, W, "w")
    ok[0, 2, 3, 4, 1] = np.nan
    with pytest.raises(VideoError, match="non-finite"):
        checked_frames(ok, 5, H, W, "w")
