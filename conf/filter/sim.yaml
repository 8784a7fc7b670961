# Oracle: reject the videos the simulator labelled as failed
name: sim
