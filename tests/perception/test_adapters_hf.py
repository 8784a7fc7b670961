"""depth=depth_anything and segmenter=grounded_sam on tiny randomly initialised models that the tests build
and save as a user's weights folder would be (config, weights, processor, tokenizer): the adapters load them
with the same ``from_pretrained`` calls real weights go through. No weights are downloaded."""
import dataclasses

import numpy as np
import pytest

pytest.importorskip("transformers")
import torch  # noqa: E402
from transformers.modeling_outputs import DepthEstimatorOutput  # noqa: E402

from plugins.depth.depth_anything import DepthAnythingDepth, steady  # noqa: E402
from plugins.segmenter import grounded_sam as gs  # noqa: E402
from plugins.segmenter.grounded_sam import GroundedSamSegmenter  # noqa: E402
from registry.artifacts import Video  # noqa: E402
from registry.options import InputError  # noqa: E402
from registry.testing import check_contract, check_options  # noqa: E402
from tests.perception.conftest import ROOT  # noqa: E402

VOCAB = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", "red", "blue", "green", "cube", "bowl", "mug", "cup"]
PROMPTS = ["red cube", "blue bowl"]


def tiny_depth(folder, metric: bool = False):
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config
    from transformers.models.dpt.image_processing_pil_dpt import DPTImageProcessorPil

    torch.manual_seed(0)
    backbone = Dinov2Config(image_size=56, patch_size=14, hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
                            intermediate_size=64, out_indices=[1, 2, 3, 4], reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=32, neck_hidden_sizes=[8, 16, 32, 32],
                                 fusion_hidden_size=16, head_hidden_size=8,
                                 depth_estimation_type="metric" if metric else "relative", max_depth=5)
    model = DepthAnythingForDepthEstimation(config)
    with torch.no_grad():  # a positive output that varies over the image (random heads give ~0 after the ReLU)
        model.head.conv3.weight.normal_(0.0, 1.0)
        model.head.conv3.bias.fill_(1.0)
    model.save_pretrained(folder)
    processor = DPTImageProcessorPil(size={"height": 56, "width": 56}, keep_aspect_ratio=True, ensure_multiple_of=14)
    processor.save_pretrained(folder)
    return folder


def tiny_detector(folder, vocab_file):
    from transformers import BertConfig, BertTokenizerFast, GroundingDinoConfig, GroundingDinoForObjectDetection, \
        GroundingDinoProcessor, SwinConfig
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import GroundingDinoImageProcessorPil

    torch.manual_seed(0)
    swin = SwinConfig(image_size=64, patch_size=4, embed_dim=8, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1],
                      window_size=4, out_indices=[2, 3, 4])
    bert = BertConfig(vocab_size=len(VOCAB), hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
                      intermediate_size=32, max_position_embeddings=64)
    config = GroundingDinoConfig(backbone_config=swin, text_config=bert, num_queries=12, encoder_layers=1,
                                 decoder_layers=2, d_model=32, encoder_ffn_dim=32, decoder_ffn_dim=32,
                                 encoder_attention_heads=2, decoder_attention_heads=2, encoder_n_points=2,
                                 decoder_n_points=2, max_text_len=32)
    GroundingDinoForObjectDetection(config).save_pretrained(folder)
    processor = GroundingDinoProcessor(image_processor=GroundingDinoImageProcessorPil(
        size={"shortest_edge": 64, "longest_edge": 96}), tokenizer=BertTokenizerFast(str(vocab_file)))
    processor.save_pretrained(folder)
    return folder


def tiny_sam(folder):
    from transformers import SamConfig, SamMaskDecoderConfig, SamModel, SamProcessor, SamPromptEncoderConfig, \
        SamVisionConfig
    from transformers.models.sam.image_processing_pil_sam import SamImageProcessorPil

    torch.manual_seed(0)
    vision = SamVisionConfig(hidden_size=16, output_channels=16, num_hidden_layers=2, num_attention_heads=2,
                             image_size=64, patch_size=8, window_size=4, global_attn_indexes=[1], num_pos_feats=8,
                             mlp_dim=32)
    prompt = SamPromptEncoderConfig(hidden_size=16, image_size=64, patch_size=8, mask_input_channels=4)
    decoder = SamMaskDecoderConfig(hidden_size=16, mlp_dim=32, num_hidden_layers=2, num_attention_heads=2,
                                   iou_head_hidden_dim=16)
    config = SamConfig(vision_config=vision, prompt_encoder_config=prompt, mask_decoder_config=decoder)
    SamModel(config).save_pretrained(folder)
    image = SamImageProcessorPil(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64},
                                 mask_size={"longest_edge": 16}, mask_pad_size={"height": 16, "width": 16})
    SamProcessor(image_processor=image).save_pretrained(folder)
    return folder


@pytest.fixture(scope="session")
def weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    (root / "vocab.txt").write_text("\n".join(VOCAB) + "\n")
    return {"depth": tiny_depth(root / "depth"), "detector": tiny_detector(root / "gdino", root / "vocab.txt"),
            "sam": tiny_sam(root / "sam")}


def scene_video(T: int = 3, H: int = 48, W: int = 64, step: int = 4) -> Video:
    """A grey table with a red square that slides right and a fixed blue one."""
    frames = np.full((T, H, W, 3), 120, dtype=np.uint8)
    frames[:, 30:44, 40:58] = (30, 40, 200)
    for t in range(T):
        frames[t, 8:22, 6 + step * t: 20 + step * t] = (200, 30, 30)
    return Video(frames=frames, fps=16.0, scene=0)


def test_options_agree_with_the_yaml_and_the_contracts_hold():
    check_contract("depth", DepthAnythingDepth)
    check_options(DepthAnythingDepth, ROOT / "conf" / "depth" / "depth_anything.yaml")
    check_contract("segmenter", GroundedSamSegmenter)
    check_options(GroundedSamSegmenter, ROOT / "conf" / "segmenter" / "grounded_sam.yaml")


# ---- depth=depth_anything ------------------------------------------------------------------------------

def test_depth_runs_the_saved_model_at_the_videos_size(weights):
    from transformers import AutoImageProcessor, DepthAnythingForDepthEstimation

    video = scene_video()
    plugin = DepthAnythingDepth(model=str(weights["depth"]), device="cpu", batch=2, align=False)
    plugin.preflight()
    out = plugin.estimate(video)
    assert out.kind == "relative_disparity" and out.depth.dtype == np.float32 and out.depth.shape == (3, 48, 64)
    assert np.isfinite(out.depth).all() and (out.depth >= 0).all() and (out.depth > 0).mean() > 0.9
    # the same numbers as the library's own pipeline on the same folder: the loading is the real one
    proc = AutoImageProcessor.from_pretrained(weights["depth"])
    model = DepthAnythingForDepthEstimation.from_pretrained(weights["depth"]).eval()
    with torch.no_grad():
        pred = model(**proc(images=list(video.frames), return_tensors="pt"))
    ref = proc.post_process_depth_estimation(pred, target_sizes=[(48, 64)] * 3)
    expected = np.maximum(ref[2]["predicted_depth"].numpy(), 0)
    np.testing.assert_allclose(out.depth[2], expected, rtol=1e-4, atol=1e-5)
    steadied = DepthAnythingDepth(model=str(weights["depth"]), device="cpu").estimate(video)
    assert steadied.depth.shape == out.depth.shape and np.isfinite(steadied.depth).all()


def test_the_depth_calibrates_to_metric(weights):
    from flows import steps

    out = DepthAnythingDepth(model=str(weights["depth"]), device="cpu").estimate(scene_video())
    metric, fit = steps.calibrate(out, np.full((48, 64), 0.8, dtype=np.float32), grid=0)
    assert metric.kind == "metric" and metric.depth.shape == (3, 48, 64) and fit["pixels"] > 100


def test_a_metric_checkpoint_gives_metric_depth(tmp_path):
    folder = tiny_depth(tmp_path / "m", metric=True)
    out = DepthAnythingDepth(model=str(folder), device="cpu").estimate(scene_video(T=2))
    assert out.kind == "metric" and (out.depth <= 5.0 + 1e-4).all()


def _jittery_forward(monkeypatch, frames: np.ndarray, rel_std: float = 0.2):
    """The model's forward replaced: a fixed disparity (near at the top, a near square where the frame's
    red pixels are) times a random scale plus a random shift per frame, as a per-frame model drifts."""
    from transformers import DepthAnythingForDepthEstimation

    rng = np.random.default_rng(0)
    calls = {"k": 0}

    def forward(self, pixel_values, **_):
        B, _, h, w = pixel_values.shape
        out = []
        for _ in range(B):
            k = calls["k"]
            calls["k"] += 1
            small = torch.nn.functional.interpolate(torch.from_numpy(frames[k]).permute(2, 0, 1)[None].float(),
                                                    size=(h, w), mode="nearest")[0]
            red = ((small[0] > 150) & (small[2] < 100)).float()
            base = 1.0 + torch.linspace(1.0, 0.0, h)[:, None].expand(h, w) + 2.0 * red
            out.append(base * (1.0 + rel_std * rng.standard_normal()) + 0.3 * rng.standard_normal())
        return DepthEstimatorOutput(predicted_depth=torch.stack(out).float())

    monkeypatch.setattr(DepthAnythingForDepthEstimation, "forward", forward)


def _jitter(depth: np.ndarray, where: np.ndarray) -> float:
    """Relative frame-to-frame change of the disparity on ``where``."""
    d = depth[:, where]
    return float(np.mean(np.abs(np.diff(d, axis=0))) / np.mean(d))


def test_steadying_removes_a_per_frame_models_scale_and_shift_jitter(weights, monkeypatch):
    frames = np.repeat(scene_video(T=1).frames, 12, axis=0)  # a static scene: the depth must not move
    video = Video(frames=frames, fps=16.0, scene=0)
    _jittery_forward(monkeypatch, frames)
    raw = DepthAnythingDepth(model=str(weights["depth"]), device="cpu", align=False).estimate(video).depth
    _jittery_forward(monkeypatch, frames)
    out = DepthAnythingDepth(model=str(weights["depth"]), device="cpu", batch=5).estimate(video).depth
    everywhere = np.ones(frames.shape[1:3], dtype=bool)
    assert _jitter(raw, everywhere) > 0.1
    assert _jitter(out, everywhere) < 0.01 * _jitter(raw, everywhere), (_jitter(out, everywhere),
                                                                        _jitter(raw, everywhere))
    # the structure of frame 0 is kept (near square nearer than the table beside it)
    assert out[-1][10:20, 8:18].mean() > 1.5 * out[-1][10:20, 30:38].mean()


def test_what_moves_is_not_averaged_with_where_it_was(weights, monkeypatch):
    video = scene_video(T=6, step=6)
    _jittery_forward(monkeypatch, video.frames, rel_std=0.0)
    out = DepthAnythingDepth(model=str(weights["depth"]), device="cpu", blend=0.2).estimate(video).depth
    red = (video.frames[-1][..., 0] > 150) & (video.frames[-1][..., 2] < 100)
    entered = red & ~((video.frames[-2][..., 0] > 150) & (video.frames[-2][..., 2] < 100))
    table_row = out[-1][8:22][~red[8:22]]
    # where the square arrived it is as near at once as the square was at frame 0 (no lag of the EMA)
    square0 = out[0][(video.frames[0][..., 0] > 150) & (video.frames[0][..., 2] < 100)]
    assert abs(np.median(out[-1][entered]) - np.median(square0)) < 0.1 * np.median(square0)
    assert np.median(out[-1][entered]) > 1.5 * np.median(table_row)


def test_steady_leaves_a_cut_alone():
    frames = np.zeros((2, 40, 40, 3), dtype=np.uint8)
    frames[1] = 255  # every pixel changed: nothing to align on
    raw = np.stack([np.full((40, 40), 1.0), np.full((40, 40), 3.0)]).astype(np.float32)
    np.testing.assert_allclose(steady(raw, frames, 0.5, 12.0, 0.2), raw)


# ---- weights not on the machine: one line at start --------------------------------------------------

def _one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def test_missing_local_weights_are_one_line_naming_the_option(tmp_path):
    with pytest.raises(InputError) as err:
        DepthAnythingDepth(model=str(tmp_path / "nowhere")).preflight()
    msg = _one_line(err)
    assert msg.startswith("depth=depth_anything: weights") and "depth.model=" in msg
    assert str(tmp_path / "nowhere") in msg


def test_a_hub_id_not_in_the_cache_is_one_line_with_the_download_command(tmp_path, monkeypatch, weights):
    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    with pytest.raises(InputError) as err:
        DepthAnythingDepth().preflight()
    msg = _one_line(err)
    assert "hf download depth-anything/Depth-Anything-V2-Small-hf" in msg and str(tmp_path / "hub") in msg
    with pytest.raises(InputError) as err:
        GroundedSamSegmenter(detector=str(weights["detector"])).preflight()
    assert "segmenter.sam=" in _one_line(err) and "facebook/sam-vit-huge" in str(err.value)


def test_a_hub_id_in_the_cache_loads_from_it(tmp_path, monkeypatch, weights):
    import shutil

    from huggingface_hub import constants

    repo = tmp_path / "hub" / "models--someone--tiny-depth"
    shutil.copytree(weights["depth"], repo / "snapshots" / ("0" * 40))
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text("0" * 40)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    plugin = DepthAnythingDepth(model="someone/tiny-depth", device="cpu")
    plugin.preflight()
    assert plugin.estimate(scene_video(T=1)).depth.shape == (1, 48, 64)


def test_weights_of_another_model_are_refused_at_preflight(weights):
    with pytest.raises(InputError) as err:
        GroundedSamSegmenter(detector=str(weights["sam"]), sam=str(weights["sam"])).preflight()
    assert "'sam' model, not grounding-dino" in _one_line(err) and "segmenter.detector" in str(err.value)


# ---- segmenter=grounded_sam ------------------------------------------------------------------------------

def test_grounded_sam_runs_the_saved_models_through_a_video(weights):
    plugin = GroundedSamSegmenter(detector=str(weights["detector"]), sam=str(weights["sam"]), device="cpu",
                                  box_threshold=0.0, text_threshold=0.0)
    plugin.preflight()
    video = scene_video()
    boxes, det = plugin.detect(video.frames[0], PROMPTS)
    assert boxes.shape == (2, 4) and not np.isnan(boxes).any() and (det > 0).all()
    assert (boxes[:, 2] >= boxes[:, 0]).all() and (boxes[:, 3] >= boxes[:, 1]).all()
    masks = plugin.segment(video, PROMPTS)
    assert masks.labels == PROMPTS and masks.index.dtype == np.uint8 and masks.index.shape == (3, 48, 64)
    assert set(np.unique(masks.index)) <= {0, 1, 2}
    assert masks.scores.shape == (3, 2) and ((masks.scores >= 0) & (masks.scores <= 1)).all()
    # nothing passes an impossible threshold: no box, empty masks, zero scores
    none = dataclasses.replace(plugin.opts, box_threshold=1.0)
    strict = GroundedSamSegmenter(**dataclasses.asdict(none))
    empty = strict.segment(Video(frames=video.frames[:1], fps=1.0, scene=0), PROMPTS)
    assert not empty.index.any() and not empty.scores.any()


def test_the_caption_tokens_of_each_prompt(weights):
    from transformers import AutoProcessor

    text, spans = gs.caption(["Red Cube", "blue  bowl."])
    assert text == "red cube. blue bowl."
    tokenizer = AutoProcessor.from_pretrained(weights["detector"]).tokenizer
    enc = tokenizer(text, return_offsets_mapping=True)
    tokens = gs.token_spans(enc["offset_mapping"], spans)
    words = [tokenizer.convert_ids_to_tokens([enc["input_ids"][j] for j in t]) for t in tokens]
    assert words == [["red", "cube"], ["blue", "bowl"]]


def test_suppression_across_prompts_drops_a_duplicate_box():
    # query 0 matches both prompts on one object; query 1 is prompt B's own, weaker, object elsewhere
    boxes = np.array([[10, 10, 30, 30], [40, 10, 60, 30], [11, 11, 31, 31]], dtype=np.float32)
    probs = np.zeros((3, 6), dtype=np.float32)
    probs[0, [1, 2]] = 0.9  # prompt A tokens 1, 2
    probs[0, [3, 4]] = 0.8  # prompt B tokens 3, 4 (the same box: "blue bowl" said of the red cube)
    probs[1, [3, 4]] = 0.6
    probs[2, [1, 2]] = 0.5  # a second, near-identical box of A's object
    tokens = [np.array([1, 2]), np.array([3, 4])]
    picked, score = gs.pick_boxes(probs, boxes, tokens, 0.3, 0.25, nms_iou=0.5)
    np.testing.assert_array_equal(picked, boxes[[0, 1]])
    np.testing.assert_allclose(score, [0.9, 0.6])
    dup, _ = gs.pick_boxes(probs, boxes, tokens, 0.3, 0.25, nms_iou=1.0)  # no suppression: B takes A's box
    np.testing.assert_array_equal(dup, boxes[[0, 0]])
    # the text threshold asks the whole phrase to match, not its colour word only
    probs[1, 4] = 0.05
    none, s = gs.pick_boxes(probs, boxes, tokens, 0.3, 0.4, nms_iou=0.5)
    assert np.isnan(none[1]).all() and s[1] == 0


def test_masks_follow_the_previous_box_and_a_lost_prompt_is_detected_again(monkeypatch):
    """The video loop with the models replaced: which boxes SAM is given, what is re-detected, who gets
    a pixel claimed twice."""
    plugin = GroundedSamSegmenter()
    H, W = 48, 64
    a_box, b_box = np.array([6, 8, 20, 22], np.float32), np.array([40, 30, 58, 44], np.float32)
    detections = []

    def detect(frame, prompts):
        detections.append(len(detections))
        # frame 0: both; later: for the lost prompt B the object A follows (taken), near where A now is
        if len(detections) == 1:
            return np.stack([a_box, b_box]), np.array([0.9, 0.7], np.float32)
        return np.stack([given[-1][0], given[-1][0] + 1]), np.array([0.9, 0.8], np.float32)

    given = []

    def masks(frame, boxes):
        given.append(boxes.copy())
        out = np.zeros((len(boxes), H, W), dtype=bool)
        for j, (x1, y1, x2, y2) in enumerate(boxes.astype(int)):
            out[j, y1:y2, x1:x2] = True
        if len(given) == 2:  # on frame 1, B's mask is lost
            out[1] = False
        return out, np.full(len(boxes), 0.5, np.float32)

    monkeypatch.setattr(plugin, "detect", detect)
    monkeypatch.setattr(plugin, "masks", masks)
    out = plugin.segment(scene_video(T=3), PROMPTS)
    assert len(detections) == 2  # frame 0, and frame 2 for the lost B
    np.testing.assert_array_equal(given[0], np.stack([a_box, b_box]))
    grown = gs.grown_box(out.index[0] == 1, 0.1)
    np.testing.assert_allclose(given[1][0], grown)  # frame 1: A's previous mask's box, grown
    assert grown[0] < a_box[0] and grown[2] > a_box[2]
    assert len(given[2]) == 1  # frame 2: B's re-detection was A's object: refused, only A segmented
    assert not (out.index[2] == 2).any() and out.scores[2, 1] == 0 and out.scores[2, 0] > 0
    assert (out.index[0] == 1).sum() == 14 * 14 and (out.index[0] == 2).sum() == 18 * 14


def test_a_pixel_claimed_by_two_prompts_goes_to_the_surer(monkeypatch):
    plugin = GroundedSamSegmenter()
    monkeypatch.setattr(plugin, "detect", lambda f, p: (np.array([[0, 0, 30, 30], [20, 20, 50, 40]], np.float32),
                                                        np.array([0.4, 0.9], np.float32)))

    def masks(frame, boxes):
        out = np.zeros((2, 48, 64), dtype=bool)
        out[0, 0:30, 0:30] = out[1, 20:40, 20:50] = True
        return out, np.ones(2, np.float32)

    monkeypatch.setattr(plugin, "masks", masks)
    index = plugin.segment(scene_video(T=1), PROMPTS).index[0]
    assert (index[20:30, 20:30] == 2).all() and (index[0:20, 0:20] == 1).all()
