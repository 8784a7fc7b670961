# segmenter=sim: oracle masks re-rendered from a sim video's hidden truth (plugins.segmenter.sim.truth_masks)
name: sim
