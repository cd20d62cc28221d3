"""Physical and experimental constants of the flocking problem (paper Sections III and VI-A)."""

T_S = 0.01
"""Sampling interval T_s in seconds (paper VI-A)."""

U_MAX = 30.0
"""Acceleration saturation per axis in m/s^2 (paper VI-A: controls saturated at [-30, 30])."""

ALTITUDE = 40.0
"""Flight altitude in metres: the middle of the paper's 38-41 m band (Fig. 6 caption)."""

DRONE_MASS = 1.0
"""Mass of each drone body in kg. With unit mass an actuator force equals the acceleration u."""
