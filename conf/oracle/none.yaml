# @package _global_
# oracle=none: every stage as configured (the ablation sweep's baseline). The other options of this group
# swap one real stage (the defaults) for its oracle (the simulator's truth), so the cost of its errors shows:
#   python -m flows.train -m task=hang,place oracle=none,tracker,mesh,segmenter,observe
