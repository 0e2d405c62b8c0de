"""Judging predictions: metrics from arrays, range bands, disparity pixels, the report writers.

Pure numpy (+ pyarrow for prediction files, matplotlib for the plots); no torch, so the
classical baseline and the SVR are scored by the same code as the networks.
"""
