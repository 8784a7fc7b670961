# Cross-fade of neighbouring frames (stand-in for RIFE)
name: linear
