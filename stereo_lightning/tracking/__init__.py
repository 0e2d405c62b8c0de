"""Estimates over time: a constant-velocity Kalman filter with gating and restarts, and its
smoother (``kalman``); pure numpy."""
