# mesh=rgbd: mesh=stereo's carved, mirrored solid with the seen surface from the capture's RGB-D depth
# (stereo disparity only where that depth has holes)
name: rgbd
erode_px: 2             # mask edge pixels dropped
voxel: 0.003            # metres (points and the solid's grid)
outlier_neighbours: 20  # statistical outlier removal: neighbours ...
outlier_std: 2.0        # ... and the spread beyond which a point goes
rim_quantile: 0.85      # the mirror plane runs through the points this far out to either side
max_faces: 4000         # the surface is decimated to at most this many triangles
min_points: 200         # fewer pixels with depth: no mesh (the object is hidden)
carve_tol: 0.003        # metres in front of the seen surface a voxel may still be solid
num_disparities: 128    # the stereo fallback (pixels without RGB-D depth): SGBM's search range ...
block_size: 5           # ... its window ...
speckle: 0.01           # ... and its speckle bound (metres)
