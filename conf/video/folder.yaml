# video=folder: recorded or separately generated videos, one per initial scene (naming: docs/capture-folder.md;
# python -m flows.export task=<task> out=DIR videos=true writes the sim's in DIR/videos)
name: folder
path: ""              # the folder of videos (000.mp4 or 000/ of PNG frames, ...); must be set: video.path=DIR/videos
capture: ""           # capture folder the videos are checked against before any work; "": the folder above path, if it is one
fps: null             # for videos without an NNN.yaml sidecar holding 'fps:' (an mp4 also carries its own)
first_frame_tol: 8.0  # mean absolute difference (0-255 levels) allowed between frame 0 and the scene's captured image
truth: true           # read NNN.truth.pkl (the sim's hidden record, from flows.export) when present; a pickle: only for folders you made
