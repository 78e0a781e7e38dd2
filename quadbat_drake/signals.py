"""Layouts of the vectors that pass between the systems: one Drake
namedview per layout, one field per element, and named slices for the
groups that are used whole. SI units; positions and velocities in the
inertial frame unless a comment says otherwise.

`View(vector).field` reads or writes one element of `vector` in place,
and `View(vector)[:]` is an array aliasing `vector`; `size(View)` is the
length of a layout.
"""

import numpy as np
from pydrake.common.containers import namedview


def size(view) -> int:
    """The number of elements of a layout."""
    return len(view.get_fields())


def zeros(view):
    """A `view` onto a new vector of zeros."""
    return view(np.zeros(size(view)))


# The quadrotor's `state` (QuadrotorPlant), and the `estimated_state` and
# `predicted_state` that stand in for it on the ground station.
QuadrotorState = namedview("QuadrotorState", [
    "x", "y", "z",  # m
    "phi", "theta", "psi",  # rad, Z-Y-X Euler angles
    "x_dot", "y_dot", "z_dot",  # m/s
    "phi_dot", "theta_dot", "psi_dot",  # rad/s, Euler-angle rates
])
QUADROTOR_POSITION = slice(0, 3)
QUADROTOR_ATTITUDE = slice(3, 6)
QUADROTOR_VELOCITY = slice(6, 9)
QUADROTOR_EULER_RATES = slice(9, 12)
QUADROTOR_POSE = slice(0, 6)  # position and attitude
QUADROTOR_RATES = slice(6, 12)  # their rates

# The ball's `state` (BallPlant).
BallState = namedview("BallState", [
    "x", "y", "z",  # m
    "vx", "vy", "vz",  # m/s
])
BALL_POSITION = slice(0, 3)
BALL_VELOCITY = slice(3, 6)

# The mocap's `quadrotor_pose` (MocapSensor), one frame.
QuadrotorPose = namedview("QuadrotorPose", [
    "valid",  # 1 when the quadrotor was seen in this frame, else 0
    "time",  # s, capture time of the frame
    "x", "y", "z",  # m
    "phi", "theta", "psi",  # rad
])
POSE_VALUES = slice(2, 8)  # the QUADROTOR_POSE measured

# The ball tracker's `ball_estimate`: the chosen trajectory's state now
# and its drag coefficient.
BallEstimate = namedview("BallEstimate", [
    "valid",  # 1 when a confirmed trajectory exists
    "x", "y", "z",  # m
    "vx", "vy", "vz",  # m/s
    "x_std", "y_std", "z_std",  # m, standard deviations
    "vx_std", "vy_std", "vz_std",  # m/s
    # The ball's drag coefficient C_d (Eq. 31) as identified, and its
    # standard deviation (0: known, as PerfectBallTracker gives it; both
    # 0 while no trajectory is confirmed).
    "drag_coefficient", "drag_coefficient_std",
])
ESTIMATE_STATE = slice(1, 7)  # the BallState estimated
ESTIMATE_STD = slice(7, 13)  # its standard deviations

# The ball tracker's `prediction`: where and when the ball descends
# through the batting plane.
Prediction = namedview("Prediction", [
    "valid",  # 1 when the tracked ball will descend through the plane
    "time",  # s (absolute), batting time
    "x", "y", "z",  # m, where it crosses the plane
    "vx", "vy", "vz",  # m/s, its velocity there
    "position_std",  # m, horizontal standard deviation
    "time_std",  # s
])
PREDICTION_POSITION = slice(2, 5)
PREDICTION_VELOCITY = slice(5, 8)

# The ball's `impact` record (BallPlant): the last impact.
Impact = namedview("Impact", [
    "count",  # number of impacts so far
    "time",  # s, time of the last impact
    "point_x", "point_y", "point_z",  # m, contact point, racket frame
    "vx_before", "vy_before", "vz_before",  # m/s, ball velocity
    "vx_after", "vy_after", "vz_after",  # m/s, ball velocity
    "restitution",  # COR applied
    "racket",  # index of the racket hit (its vehicle's, BallPlant)
])
IMPACT_POINT = slice(2, 5)
IMPACT_VELOCITY_BEFORE = slice(5, 8)
IMPACT_VELOCITY_AFTER = slice(8, 11)

# The stabiliser's `command` (FiniteHorizonLqr), and the planner's
# `feedforward` that the LQR corrects into it: the same layout.
Command = namedview("Command", [
    "U1",  # N, collective thrust
    "phi", "theta",  # rad, attitude set-point
    "phi_dot", "theta_dot",  # rad/s, the reference's
    "phi_ddot", "theta_ddot",  # rad/s^2, the reference's
])
COMMAND_INPUTS = slice(0, 3)  # [U1, phi, theta]: the LQR's inputs
COMMAND_ATTITUDE = slice(1, 3)
COMMAND_DERIVATIVES = slice(3, 7)  # the attitude's rates and accelerations
COMMAND_ATTITUDE_ACCELERATIONS = slice(5, 7)

# The planner's `reference` (at the time the controller acts on) and
# `desired_state` (now): the reference's state, in the LQR's order.
ReferenceState = namedview("ReferenceState", [
    "x", "x_dot",  # m, m/s
    "y", "y_dot",
    "z", "z_dot",
    "phi", "theta",  # rad
])
REFERENCE_W_PERP = slice(0, 6)  # w_perp of the translational LQR

# The Smith predictor's `disturbance`: what the model does not know, as
# the LQR cancels it.
Disturbance = namedview("Disturbance", [
    "ax", "ay",  # m/s^2, a constant horizontal acceleration (wind)
    "thrust_error",  # the actual specific thrust over the model's, minus 1
])

# The COR estimator's `restitution` output (RestitutionEstimator). Before
# the first bat the COR is the model's (the racket's centre value, at
# radial distance 0) with the prior standard deviation, and the time is -1.
RestitutionEstimate = namedview("RestitutionEstimate", [
    "count",  # bats measured so far
    "restitution",  # COR of the latest bat measured
    "restitution_std",  # its standard deviation
    "time",  # s, impact time of that bat
    "radial_distance",  # m, its contact point's distance from the centre
    # Inverse-variance weighted mean of the COR of all bats measured (at
    # their several contact points), and its standard deviation.
    "mean_restitution", "mean_restitution_std",
])

# The juggling learner's `aim`: what the planner aims the next bat at.
Aim = namedview("Aim", [
    "x", "y", "z",  # m, the target: where the ball is to come down
    "apex_height",  # m above the batting point
    "restitution",  # the racket's COR the planner assumes
    "bats",  # bats observed so far (apex and landing)
    # m, the latest bat's observed errors: landing (x, y) and apex
    "landing_error_x", "landing_error_y", "apex_error",
])
AIM_TARGET = slice(0, 3)
