"""The calibrated depth where the scene moved: what the tracker registers on. A thin object lifted in
front of the void beyond the table (no depth there) keeps its depth: the model's smeared edges mix it
with its valid neighbours only."""
from flows import steps
from plugins.depth.sim import SimDepth
from plugins.sim.metrics import depth_quality
from plugins.video.sim import SimVideo


def test_the_calibrated_depth_of_a_lifted_hanger(scene_of):
    task, cap, prompts, _ = scene_of("hang")
    video = SimVideo(failure_rate=0.0, hand_rate=0.0).generate(cap, 1, prompts, task, seed=1)
    q = depth_quality(steps.calibrate(SimDepth(truth_every=4).estimate(video), cap.scenes[1].depth)[0], {})
    assert q["depth_absrel_moving"] < 0.03 and q["depth_absrel"] < 0.01, q
