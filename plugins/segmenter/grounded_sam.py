"""segmenter=grounded_sam: Grounded SAM through transformers (GroundingDINO boxes, SAM masks).

As the seed does it (Section 3.3.1), all prompts go to the detector in one caption, in one pass, so that
non-maximum suppression works across prompts: a box claimed by one prompt cannot be taken again by
another ("red mug" and "red cup" on the same mug). Per prompt the best box left after that suppression
is its object; SAM turns the boxes into masks.

Through the video: the seed propagates with SAM 2's video predictor. This adapter uses plain SAM (SAM 2
needs torchvision in transformers), re-prompted on every frame with the box of the previous frame's mask
grown by ``track_margin``. That keeps each prompt on the object it started on, where a fresh detection
per frame could jump to a look-alike, and costs one SAM pass per frame. A prompt whose mask was lost
(empty) is detected again on that frame. Pixels claimed by two prompts' masks go to the higher score.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plugins.common.hf import check_device, load_once, pick_device, weights_dir
from registry.artifacts import Masks, Video
from registry.contracts import SegmenterPlugin
from registry.options import check

WHERE = "segmenter=grounded_sam"
DETECTOR_TYPES = ("grounding-dino", "mm-grounding-dino")


def caption(prompts: list[str]) -> tuple[str, list[tuple[int, int]]]:
    """GroundingDINO's caption (lower case, each phrase ended by '.') and each prompt's character span."""
    text, spans = "", []
    for p in prompts:
        phrase = " ".join(p.lower().replace(".", " ").split())
        spans.append((len(text), len(text) + len(phrase)))
        text += phrase + ". "
    return text.strip(), spans


def token_spans(offsets: list[tuple[int, int]], spans: list[tuple[int, int]]) -> list[np.ndarray]:
    """Per prompt, the indices of its tokens (from the tokenizer's character offsets)."""
    return [np.array([j for j, (a, b) in enumerate(offsets) if b > a and a >= s and b <= e], dtype=np.int64)
            for s, e in spans]


def box_iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    x1, y1 = np.maximum(box[0], boxes[:, 0]), np.maximum(box[1], boxes[:, 1])
    x2, y2 = np.minimum(box[2], boxes[:, 2]), np.minimum(box[3], boxes[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area = lambda b: np.clip(b[..., 2] - b[..., 0], 0, None) * np.clip(b[..., 3] - b[..., 1], 0, None)  # noqa: E731
    return inter / np.maximum(area(box) + area(boxes) - inter, 1e-9)


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float) -> np.ndarray:
    """Indices of the boxes kept by greedy non-maximum suppression, best first (torchvision's ``nms``,
    which is not a dependency)."""
    order, keep = np.argsort(-scores, kind="stable"), []
    while order.size:
        i, order = order[0], order[1:]
        keep.append(i)
        order = order[box_iou(boxes[i], boxes[order]) <= iou]
    return np.array(keep, dtype=np.int64)


def pick_boxes(probs: np.ndarray, boxes: np.ndarray, tokens: list[np.ndarray], box_threshold: float,
               text_threshold: float, nms_iou: float) -> tuple[np.ndarray, np.ndarray]:
    """The best box per prompt after global suppression: (n x 4 xyxy, NaN where none; n scores, 0 there).

    ``probs`` is Q x L (each query's match to each caption token), ``boxes`` Q x 4. A query is a
    candidate for a prompt when its best token of that prompt passes ``box_threshold`` (GroundingDINO's
    box score, on that prompt's tokens) and its mean over them passes ``text_threshold`` (the whole
    phrase matches, not only its colour word). Suppression runs over the candidates of all prompts."""
    cand_box, cand_score, cand_prompt = [], [], []
    for i, tok in enumerate(tokens):
        if tok.size == 0:
            continue
        p = probs[:, tok]
        ok = np.nonzero((p.max(1) > box_threshold) & (p.mean(1) > text_threshold))[0]
        cand_box.append(boxes[ok])
        cand_score.append(p.max(1)[ok])
        cand_prompt.append(np.full(len(ok), i))
    out_box = np.full((len(tokens), 4), np.nan, dtype=np.float32)
    out_score = np.zeros(len(tokens), dtype=np.float32)
    if not cand_box or not sum(len(c) for c in cand_box):
        return out_box, out_score
    b, s, who = np.concatenate(cand_box), np.concatenate(cand_score), np.concatenate(cand_prompt)
    for k in nms(b, s, nms_iou):  # best first: the first kept box of a prompt is its best
        if out_score[who[k]] == 0:
            out_box[who[k]], out_score[who[k]] = b[k], s[k]
    return out_box, out_score


def grown_box(mask: np.ndarray, margin: float) -> np.ndarray | None:
    """The box (xyxy) around ``mask`` grown by ``margin`` of its size on every side (the object moved
    since), within the image; None for an empty mask."""
    v, u = np.nonzero(mask)
    if not len(u):
        return None
    H, W = mask.shape
    x1, y1, x2, y2 = u.min(), v.min(), u.max() + 1.0, v.max() + 1.0
    dx, dy = margin * (x2 - x1) + 1.0, margin * (y2 - y1) + 1.0
    return np.array([max(x1 - dx, 0), max(y1 - dy, 0), min(x2 + dx, W), min(y2 + dy, H)], dtype=np.float32)


class GroundedSamSegmenter(SegmenterPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        # Grounded-SAM's demo checkpoints: GroundingDINO Swin-T (OGC) and SAM ViT-H
        detector: str = "IDEA-Research/grounding-dino-tiny"
        sam: str = "facebook/sam-vit-huge"
        box_threshold: float = 0.3  # Grounded-SAM's grounded_sam_demo.py default
        text_threshold: float = 0.25  # same
        nms_iou: float = 0.5  # Grounded-SAM's NMS over all tags (automatic_label_ram_demo.py)
        track_margin: float = 0.1  # the previous mask's box grown by this share of its size per side
        device: str = "auto"  # auto: the first CUDA GPU when there is one, else the CPU

        def __post_init__(self):
            check_device(self.device)
            for k in ("box_threshold", "text_threshold", "nms_iou"):
                check(0.0 <= getattr(self, k) <= 1.0, k, f"must be in [0, 1], got {getattr(self, k)}")
            check(self.track_margin >= 0, "track_margin", f"must be >= 0, got {self.track_margin}")

    def _folders(self):
        return (weights_dir(self.opts.detector, WHERE, "segmenter.detector", DETECTOR_TYPES),
                weights_dir(self.opts.sam, WHERE, "segmenter.sam", ("sam",)))

    def preflight(self) -> None:
        self._folders()

    def _loaded(self):
        det_dir, sam_dir = self._folders()
        device = pick_device(self.opts.device)

        def detector():
            from transformers import AutoModelForZeroShotObjectDetection, AutoProcessor

            model = AutoModelForZeroShotObjectDetection.from_pretrained(str(det_dir)).to(device).eval()
            return AutoProcessor.from_pretrained(str(det_dir)), model

        def sam():
            from transformers import SamModel, SamProcessor

            return SamProcessor.from_pretrained(str(sam_dir)), SamModel.from_pretrained(str(sam_dir)).to(device).eval()

        return (load_once(("grounding_dino", str(det_dir), device), detector),
                load_once(("sam", str(sam_dir), device), sam), device)

    def detect(self, frame: np.ndarray, prompts: list[str]) -> tuple[np.ndarray, np.ndarray]:
        """The best box of every prompt on ``frame`` (n x 4 xyxy pixels, NaN: none) and its score."""
        import torch

        (processor, model), _, device = self._loaded()
        text, spans = caption(prompts)
        inputs = processor(images=frame, text=text, return_tensors="pt").to(device)
        with torch.inference_mode():
            out = model(**inputs)
        probs = out.logits[0].sigmoid().float().cpu().numpy()
        cx, cy, w, h = out.pred_boxes[0].float().cpu().numpy().T  # normalised centre and size
        H, W = frame.shape[:2]
        boxes = np.stack([(cx - w / 2) * W, (cy - h / 2) * H, (cx + w / 2) * W, (cy + h / 2) * H], axis=1)
        offsets = processor.tokenizer(text, return_offsets_mapping=True)["offset_mapping"]
        tokens = [t[t < probs.shape[1]] for t in token_spans(offsets, spans)]
        o = self.opts
        return pick_boxes(probs, boxes, tokens, o.box_threshold, o.text_threshold, o.nms_iou)

    def masks(self, frame: np.ndarray, boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SAM's mask (k x H x W bool) and predicted IoU (k, in [0, 1]) for each box (k x 4 xyxy)."""
        import torch

        _, (processor, model), device = self._loaded()
        inputs = processor(images=frame, input_boxes=[boxes.tolist()], return_tensors="pt").to(device)
        with torch.inference_mode():
            out = model(pixel_values=inputs["pixel_values"], input_boxes=inputs["input_boxes"],
                        multimask_output=False)
        masks = processor.post_process_masks(out.pred_masks.float().cpu(), inputs["original_sizes"].cpu(),
                                             inputs["reshaped_input_sizes"].cpu())[0][:, 0]
        return masks.numpy().astype(bool), np.clip(out.iou_scores[0, :, 0].float().cpu().numpy(), 0.0, 1.0)

    def segment(self, video: Video, prompts: list[str]) -> Masks:
        T, H, W = video.frames.shape[:3]
        n = len(prompts)
        index = np.zeros((T, H, W), dtype=np.uint8)
        scores = np.zeros((T, n), dtype=np.float32)
        if n == 0:
            return Masks(labels=[], index=index, scores=scores)
        boxes, det = self.detect(video.frames[0], prompts)
        for t in range(T):
            if t > 0:
                boxes, det = self._follow(video.frames[t], prompts, index[t - 1], det)
            have = np.nonzero(~np.isnan(boxes[:, 0]))[0]
            if not len(have):
                continue
            masks, iou = self.masks(video.frames[t], boxes[have])
            conf = det[have] * iou
            for j in np.argsort(-conf, kind="stable"):  # a pixel claimed twice goes to the surer prompt
                free = masks[j] & (index[t] == 0)
                if free.any():
                    index[t][free] = have[j] + 1
                    scores[t, have[j]] = conf[j]
        return Masks(labels=list(prompts), index=index, scores=scores)

    def _follow(self, frame: np.ndarray, prompts: list[str], previous: np.ndarray, det: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """This frame's box per prompt: around the previous mask, or detected afresh where it was lost."""
        boxes = np.full((len(prompts), 4), np.nan, dtype=np.float32)
        for i in range(len(prompts)):
            b = grown_box(previous == i + 1, self.opts.track_margin)
            if b is not None:
                boxes[i] = b
        lost = np.isnan(boxes[:, 0])
        if lost.any():
            fresh, fresh_det = self.detect(frame, prompts)
            followed = [grown_box(previous == i + 1, 0.0) for i in np.nonzero(~lost)[0]]
            for i in np.nonzero(lost)[0]:
                # an object another prompt follows is taken (the suppression across prompts, over time)
                taken = followed and not np.isnan(fresh[i, 0]) and \
                    box_iou(fresh[i], np.stack(followed)).max() > self.opts.nms_iou
                boxes[i], det[i] = (np.nan, 0.0) if taken else (fresh[i], fresh_det[i])
        return boxes, det
