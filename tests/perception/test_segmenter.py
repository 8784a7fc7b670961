"""segmenter=color against a same-named distractor: in pour, the skin-coloured hand over the strings is
named "orange", as the teacup is; the mask must stay on the teacup."""

import numpy as np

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


def test_the_teacup_mask_does_not_take_in_the_hand_that_touches_it(scene_of):
    """Where the hand comes down beside the cup, the two orange blobs become one; the mask must not grow
    into the hand (it did: the cup's IoU fell to ~0.1 for the rest of the video)."""
    task, cap, prompts, _ = scene_of("pour")
    video = SimVideo(failure_rate=0.0, hand_rate=1.0, n_frames=81, fps=16).generate(cap, 0, prompts, task, seed=0)
    true = truth_masks(video, prompts.objects).of(prompts.target)
    masks = ColorSegmenter().segment(video, prompts.objects).of(prompts.target)
    iou = (masks & true).sum((1, 2)) / np.maximum((masks | true).sum((1, 2)), 1)
    assert iou.mean() > 0.85 and np.percentile(iou, 10) > 0.6, np.round(iou[::5], 2)


def test_a_mask_comes_back_whole_when_the_object_is_uncovered_at_once():
    """A blue cup hidden behind a green mug carried past it for longer than the growth window, and then
    uncovered in one frame, is its own size again, not a merge (in align the target's mask stayed on the
    sliver seen while it was hidden: IoU 0.19 for the rest of the video)."""
    T, H, W = 60, 120, 160
    frames = np.zeros((T, H, W, 3), dtype=np.uint8)
    yy, xx = np.mgrid[:H, :W]
    cup = (yy - 60) ** 2 + (xx - 80) ** 2 < 25 ** 2
    for t in range(T):
        frames[t][cup] = (30, 60, 220)
        if 10 <= t < 40:  # the green mug covers all but a sliver of the cup's top
            frames[t, 42:, 40:120] = (40, 200, 40)
    from registry.artifacts import Video
    masks = ColorSegmenter().segment(Video(frames=frames, fps=16.0, scene=0), ["blue cup", "green mug"])
    blue = masks.of("blue cup")
    assert blue[20].sum() < 0.3 * cup.sum()  # hidden: only the sliver
    iou = (blue[41:] & cup).sum((1, 2)) / (blue[41:] | cup).sum((1, 2))
    assert iou.min() > 0.95, np.round(iou, 2)
