"""The planning core: robot profiles, B-spline maths, SQP, feasibility. Knows nothing of who calls it."""
