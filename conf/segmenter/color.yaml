# Masks of '<basic_color> <object_type>' prompts by colour, all prompts in one pass
name: color
min_area: 80       # pixels; smaller blobs are noise
join_px: 4         # blobs this close to the main one belong to the same object (split by a string)
close_px: 2        # morphological closing radius
shade_tol: 0.04    # chromaticity distance within which a darker pixel is the same surface (0: no growth)
shade_floor: 40.0  # brightness (r + g + b) below which a pixel is shadow, not object
track: true        # later frames keep to the blob overlapping the previous frame's mask
max_growth: 1.6    # a mask past this times its recent size has merged with a same-coloured thing (a hand) ...
growth_window: 16  # ... its recent size: the median area over this many frames (0: no check)
motion_px: 6       # ... and while merged it keeps within this many pixels of its last mask before
