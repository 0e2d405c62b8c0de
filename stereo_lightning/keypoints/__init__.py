"""A stereo key-point estimator beyond the thesis: landmarks detected in each image,
triangulated through the dataset's rig and fitted to the family's template (docs/keypoints.md).

The geometry here is numpy only; the network and its task live beside it and import torch.
"""
