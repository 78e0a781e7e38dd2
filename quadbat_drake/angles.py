"""Angle helpers shared by the estimator, the Smith predictor and the
stabiliser."""

import numpy as np


def wrap_angle(angle):
    """`angle` (rad, scalar or array) wrapped to [-pi, pi)."""
    return (angle + np.pi) % (2 * np.pi) - np.pi
