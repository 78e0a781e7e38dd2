"""Controllers: the on-board attitude stabiliser, the translational LQR
(with its Riccati recursion), the Smith predictor and the
cascade's linear analysis."""

from quadbat_drake.control.finite_horizon_lqr import riccati_gains

__all__ = ["riccati_gains"]
