# interpolator=flow: in-between frames warped along bidirectional optical flow (OpenCV DIS), not blended
name: flow
preset: fast            # DIS preset: ultrafast | fast | medium (fast: the PSNR of medium at 2.4x the speed)
consistency_px: 1.5     # forward-backward flow disagreement (px) at which a warp's weight falls to 1/e
