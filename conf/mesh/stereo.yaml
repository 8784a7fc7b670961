# mesh=stereo: SGBM disparity of the stereo pair, the masked points carved into a solid, completed by
# mirroring about the vertical plane through the visible rim, its surface by marching cubes
name: stereo
num_disparities: 128    # SGBM's search range (a multiple of 16)
block_size: 5           # SGBM's matching window (odd)
erode_px: 2             # mask edge pixels dropped
voxel: 0.003            # metres (points and the solid's grid)
outlier_neighbours: 20  # statistical outlier removal: neighbours ...
outlier_std: 2.0        # ... and the spread beyond which a point goes
rim_quantile: 0.85      # the mirror plane runs through the points this far out to either side
max_faces: 4000         # the surface is decimated to at most this many triangles
min_points: 200         # fewer matched pixels: no mesh (hidden or unmatched)
speckle: 0.01            # metres off the local median: a stereo mismatch, filled from its neighbours
carve_tol: 0.003        # metres in front of the stereo surface a voxel may still be solid
