"""depthloop: monocular disparity, iterative hole filling of stereo disparity maps, completion."""
