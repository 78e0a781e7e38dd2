"""Ground-station estimators: the quadrotor state estimator and the ball
tracker (Algorithm 1)."""
