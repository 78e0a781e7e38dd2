"""Physical plants: the quadrotor, the ball and the racket."""
