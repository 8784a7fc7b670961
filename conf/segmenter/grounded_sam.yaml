# segmenter=grounded_sam: GroundingDINO boxes for all prompts in one pass, NMS across prompts, SAM masks;
# through the video SAM is re-prompted with the previous mask's box (re-detected where a mask was lost)
name: grounded_sam
detector: IDEA-Research/grounding-dino-tiny  # a hub id in the local HF cache, or a folder of weights
sam: facebook/sam-vit-huge                   # same
box_threshold: 0.3   # a query's best token of a prompt must pass this (Grounded-SAM's demo default)
text_threshold: 0.25 # and its mean over the prompt's tokens this (same)
nms_iou: 0.5         # suppression across all prompts' boxes (Grounded-SAM's NMS over tags)
track_margin: 0.1    # the previous mask's box grown by this share of its size per side
device: auto         # auto: the first CUDA GPU when there is one, else the CPU
