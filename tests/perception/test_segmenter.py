"""segmenter=color against a same-named distractor: in pour, the skin-coloured hand over the strings is
named "orange", as the teacup is; the mask must stay on the teacup."""

from plugins.common.palette import PALETTE, name_pixels
from plugins.segmenter.color import ColorSegmenter
from plugins.segmenter.sim import truth_masks
from plugins.sim import metrics
from plugins.video.sim import SimVideo


def test_the_hand_is_seen_and_not_taken_for_the_orange_teacup(scene_of):
    task, cap, prompts, _ = scene_of("pour")
    video = SimVideo(failure_rate=0.0, hand_rate=1.0, n_frames=41, fps=8).generate(cap, 1, prompts, task, seed=1)
    assert video.truth["hand"]
    cup = prompts.target
    true = truth_masks(video, prompts.objects)
    orange = name_pixels(video.frames[-1]) == PALETTE.index("orange")
    hand_px = (orange & (true.index[-1] == 0)).sum()
    assert hand_px > 500  # the distractor is really there, and as large as the cup
    masks = ColorSegmenter().segment(video, prompts.objects)
    q = metrics.mask_quality(masks, {"interpolator": video})
    assert q["mask_iou_hand"] > 0.95, q
    cup_true = true.of(cup)[-1]
    assert (masks.of(cup)[-1] & ~cup_true).sum() < 0.1 * cup_true.sum()
