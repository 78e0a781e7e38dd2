"""Planning: shooting the batted ball to the target, the terminal state
(Eq. 32), the references of Section 4.1 and the batting planner."""
