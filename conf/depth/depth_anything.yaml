# depth=depth_anything: Depth Anything V2 (transformers) per frame -> relative disparity, made steady over
# time (each frame's scale/shift fitted onto the previous output on unchanged pixels, then averaged there)
name: depth_anything
model: depth-anything/Depth-Anything-V2-Small-hf  # a hub id in the local HF cache, or a folder of weights
device: auto       # auto: the first CUDA GPU when there is one, else the CPU
batch: 8           # frames per forward pass
align: true        # fit every frame's scale and shift onto the previous output
blend: 0.5         # weight of the new frame on unchanged pixels (1: no temporal averaging)
still: 12.0        # largest colour change (0-255, any channel) of an unchanged pixel
trim: 0.2          # share of the worst residuals left out of the alignment fit
