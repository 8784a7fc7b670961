# tracker=icp: model-based 6D tracking on RGB-D (open3d point-to-plane ICP): a global search over
# orientations on frame 0, then frame to frame; per-frame confidence; re-registration when lost
name: icp
model_points: 4000    # points sampled on each mesh
voxel: 0.004          # metres: the observed cloud's voxel size
max_points: 600       # observed points kept per frame
inlier: 0.01           # metres: an observed point this near the model agrees with it (calibrated depth is off by ~1%)
track_dist: 0.06      # metres: ICP's first correspondence distance from the predicted pose
iterations: 20        # per ICP stage
spins: 3              # turns about z per cube rotation at registration (24 x spins hypotheses)
polish_top: 4         # best fits refined again from small turns about them ...
polish_deg: 15.0      # ... of this many degrees about each axis
tie: 0.05             # fits this close to the best score may be its symmetric twins
min_confidence: 0.6   # below: the track is lost on that frame (re-registration is tried)
min_pixels: 30        # fewer masked depth pixels: nothing to track
erode_px: 2           # the mask's edge pixels (mixed depth) are dropped
retry_every: 4         # while lost, registration from scratch is tried on every n-th frame
max_turn_deg: 10.0    # per frame since the last good one: how far tracking or a re-registration may turn (no flips to a twin)
hold_tie: 0.03        # frame to frame: the expected orientation is kept unless a turn fits this much better
hold_iterations: 3    # ... after so many ICP steps from it
reach_deg: 45.0       # re-registration: grid starts whose coarse pass ends this far beyond that bound are dropped (the fine pass turns < 30 deg)
handle_px: 12         # first registration: a round body's turn about its axis (a mug's) from its handle's silhouette, where it agrees with the mask beside the body's on this many more pixels than the fit's (0: off)
upright_deg: 25.0     # first registration: fits with the mesh's up this near the capture's are preferred (the object rests as captured; 0: off)
