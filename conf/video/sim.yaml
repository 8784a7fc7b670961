# video=sim: string-puppet demonstration videos rendered in the embedded world (stand-in for a video model)
name: sim
n_frames: 81
fps: 16
failure_rate: 0.2     # share of videos with an injected, labelled failure
hand_rate: 0.25       # share of videos with a skin-coloured hand over the strings (a same-named distractor for an orange object)
string_count: 4
string_radius: 0.0015  # metres
