"""The classical baseline of automated aerial refuelling: SGBM stereo → point cloud → ICP.

Implemented here (OpenCV's StereoSGBM, scipy's cKDTree; no Open3D) so that the thesis's
comparison with the industry standard is made on the same test sets as the networks.
"""

# How every report names this baseline's rows (compare, robustness, reproduce, demo, gap).
LABEL = "SGBM + ICP"
