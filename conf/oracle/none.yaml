# @package _global_
# oracle=none: every stage as configured (the ablation sweep's baseline). The other options of this group
# swap one real stage for its oracle (the simulator's truth), so the cost of that stage's errors shows:
#   python -m flows.train -m task=hang,place oracle=none,tracker,mesh,segmenter,observe
