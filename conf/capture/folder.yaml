# capture=folder: a real capture read from a directory (layout: docs/capture-folder.md;
# python -m flows.export task=<task> out=DIR writes the sim's capture in it)
name: folder
path: ""              # the capture folder (relative to the working directory); must be set: capture.path=DIR
depth_png_unit: 0.001  # metres per step of a 16-bit depth PNG (0.001: millimetres); .npy/.npz are metres
truth: true           # read the sim's hidden record (truth.pkl, written by flows.export) when present; a pickle: only for folders you made
