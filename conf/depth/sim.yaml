# depth=sim: relative disparity a / depth + c (unknown a, c per video) re-rendered from a sim video's truth,
# with a monocular video-depth model's errors: smooth spatial bias, temporal jitter, smeared depth edges, noise
name: sim
noise: 0.003        # per-pixel multiplicative noise (std) on the disparity
bias: 0.02          # amplitude of the smooth spatial bias (relative disparity)
jitter: 0.005       # per-frame relative error of the scale and the shift (std)
edge_px: 2          # pixels beside a depth edge whose disparity is smeared across it
seed: 0
truth_every: 8      # keep every 8th frame's metric depth in the hidden record, for the AbsRel metric
