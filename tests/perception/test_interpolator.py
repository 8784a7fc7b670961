"""interpolator=flow against frames the sim renders at the in-between times."""
import numpy as np

from plugins.interpolator.flow import FlowInterpolator
from plugins.interpolator.linear import LinearInterpolator
from plugins.sim.metrics import interpolation_quality
from plugins.video.sim import SimVideo


def test_flow_warps_where_a_crossfade_doubles(scene_of):
    task, cap, prompts, meshes = scene_of("place")
    video = SimVideo(failure_rate=0.0, n_frames=33).generate(cap, 1, prompts, task, seed=1)
    flow = FlowInterpolator().interpolate(video, 2)
    assert len(flow.frames) == 65 and flow.fps == 32.0
    assert np.array_equal(flow.frames[::2], video.frames)  # the generated frames are kept as they are
    q_flow = interpolation_quality(flow, {"factor": 2})
    q_fade = interpolation_quality(LinearInterpolator().interpolate(video, 2), {"factor": 2})
    # where the object moves, the warped frame is much nearer the true one than the cross-fade
    assert q_flow["interp_psnr_moving_db"] > q_fade["interp_psnr_moving_db"] + 2.0, (q_flow, q_fade)
    assert q_flow["interp_psnr_db"] > 27.0, q_flow
