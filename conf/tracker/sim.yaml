# tracker=sim: object poses in the camera frame from a sim video's hidden truth, with small noise
name: sim
noise_t: 0.002      # metres (norm std of the translation noise)
noise_r_deg: 1.0    # degrees (norm std of the rotation noise)
seed: 0
