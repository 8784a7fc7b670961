# depth=sim: relative disparity a / depth + c (unknown a, c per video, multiplicative noise) re-rendered from a sim video's truth
name: sim
noise: 0.01         # multiplicative noise (std) on the disparity
seed: 0
truth_every: 8      # keep every 8th frame's metric depth in the hidden record, for the AbsRel metric
