# capture=sim: RGBD images of the demo scenes and one stereo pair, rendered in the embedded MuJoCo world
name: sim
n_scenes: 15
baseline: 0.12    # metres between the stereo cameras (right one along +x of the left)
height: 480
width: 640
