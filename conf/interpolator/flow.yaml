# interpolator=flow: in-between frames warped along bidirectional optical flow (OpenCV DIS), not blended
name: flow
preset: medium          # DIS preset: ultrafast | fast | medium
consistency_px: 1.5     # forward-backward flow disagreement (px) at which a warp's weight falls to 1/e
