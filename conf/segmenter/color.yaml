# Masks of '<basic_color> <object_type>' prompts by colour, all prompts in one pass
name: color
min_area: 80       # pixels; smaller blobs are noise
join_px: 4         # blobs this close to the main one belong to the same object (split by a string)
close_px: 2        # morphological closing radius
