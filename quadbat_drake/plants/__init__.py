"""Physical plants: the quadrotor, the ball (and its model, Eq. 31) and
the racket."""
