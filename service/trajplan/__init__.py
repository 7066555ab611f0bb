"""trajplan: time-jerk optimal quintic B-spline trajectories through joint-space waypoints."""

__version__ = "0.1.0"
