"""The real (non-sim) perception plugins of the slice on synthetic images."""
import numpy as np
import pytest

import registry
from plugins.common.palette import PALETTE, name_pixels, split_name
from plugins.filter.trajectory import TrajectoryFilter
from registry.artifacts import Demo, PoseTrack, Prompts, Video

COLOURS = {"purple": (120, 40, 170), "blue": (30, 60, 200), "red": (200, 30, 30), "green": (40, 170, 60),
           "yellow": (220, 200, 30), "orange": (230, 120, 20), "white": (235, 235, 235), "black": (5, 5, 5)}


def scene(mug_xy, h=120, w=160):
    img = np.zeros((h, w, 3), np.uint8)
    img[60:100, 90:140] = COLOURS["blue"]  # the still target
    x, y = mug_xy
    img[y:y + 15, x:x + 12] = COLOURS["purple"]
    return img


def test_palette_names_basic_colours():
    for name, rgb in COLOURS.items():
        img = np.full((4, 4, 3), rgb, np.uint8)
        assert PALETTE[name_pixels(img)[0, 0]] == name
    assert split_name("blue coffee machine") == ("blue", "coffee machine")
    with pytest.raises(ValueError, match="basic_color"):
        split_name("light blue mug")


def test_prompter_reads_types_from_prompt_and_colours_from_images():
    p = registry.load("prompter", "template")
    images = [scene((10 + 7 * i, 20 + 3 * i)) for i in range(5)]
    out = p.expand("Place the mug under the coffee machine", images)
    assert (out.grasp, out.target) == ("purple mug", "blue coffee machine")
    words = len(out.extended.split())
    assert 150 <= words <= 190, words
    assert "No hands, no human figures, no body parts appear at any time." in out.extended
    assert len(out.extended.split("\n\n")) == 2
    # colours named in the prompt win over the images
    out2 = p.expand("Stack the yellow bowl inside the blue bowl", images)
    assert (out2.grasp, out2.target) == ("yellow bowl", "blue bowl")


def test_colour_segmenter_masks_each_prompt_once():
    seg = registry.load("segmenter", "color")
    frames = np.stack([scene((10, 20)), scene((30, 25))])
    frames[:, 27, :] = 200  # a white string crossing the mug
    m = seg.segment(Video(frames, 16, 0), ["purple mug", "blue coffee machine"])
    mug = m.of("purple mug")
    assert mug[0, 20:35, 10:22].mean() > 0.8 and mug[1, 25:40, 30:42].mean() > 0.8
    assert not (mug & m.of("blue coffee machine")).any()
    assert m.of("blue coffee machine")[0, 60:100, 90:140].mean() > 0.95


def test_linear_interpolator_doubles_the_rate_and_keeps_originals():
    frames = np.random.default_rng(0).integers(0, 255, (5, 8, 8, 3), dtype=np.uint8)
    out = registry.load("interpolator", "linear").interpolate(Video(frames, 16, 0), 2)
    assert len(out.frames) == 9 and out.fps == 32
    assert np.array_equal(out.frames[::2], frames)


def _demo(final_x=0.0, jump=False, n=60):
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, 0, 3] = np.linspace(0.3, final_x, n)
    if jump:
        T[30, 1, 3] = 0.2
    return Demo(scene=0, fps=32, T_target_grasp=T)


def _track(n=60, drift=0.0):
    tgt = np.tile(np.eye(4), (n, 1, 1))
    tgt[:, 0, 3] = np.linspace(0, drift, n)
    return PoseTrack(32, {"g": tgt.copy(), "t": tgt}, {"g": np.ones(n, bool), "t": np.ones(n, bool)})


def test_trajectory_filter_rejects_jumps_drift_and_outlying_ends():
    demos = [_demo() for _ in range(5)] + [_demo(jump=True), _demo(final_x=0.1), _demo()]
    tracks = [_track() for _ in range(7)] + [_track(drift=0.05)]
    v = TrajectoryFilter().judge(demos, tracks, Prompts("", "", grasp="g", target="t"), {}, None)
    assert v.keep == [True] * 5 + [False, False, False]
    assert "jumps" in v.reasons[5] and "consensus" in v.reasons[6] and "target moves" in v.reasons[7]


def test_trajectory_filter_finds_the_target_by_name_not_by_order():
    """The moving target is found whichever way round the track lists the objects."""
    demos = [_demo() for _ in range(4)]
    tracks = [_track() for _ in range(3)] + [_track(drift=0.05)]
    tracks[3] = PoseTrack(32, {"t": tracks[3].poses["t"], "g": tracks[3].poses["g"]}, tracks[3].valid)
    v = TrajectoryFilter().judge(demos, tracks, Prompts("", "", grasp="g", target="t"), {}, None)
    assert v.keep == [True, True, True, False] and "target moves" in v.reasons[3]
