"""Independent reference pieces for the DNN block tests (no fmuloop code): the inertia
parameters and mass matrix M(q) of the two-link robot (3-43) and the sigmoid activation with its
bias row."""
from __future__ import annotations

import math

import numpy as np

#: p1, p2, p3 (kg m^2) of section 3.5
P = (3.473, 0.196, 0.242)


def mass(q2):
    """M(q) of (3-43) at the second joint angle ``q2``."""
    c2 = math.cos(q2)
    return np.array([[P[0] + 2 * P[2] * c2, P[1] + P[2] * c2], [P[1] + P[2] * c2, P[1]]])


def sigma(xi):
    """[1, s(xi_1), ..., s(xi_L)] with the logistic sigmoid s."""
    return np.concatenate([[1.0], 1.0 / (1.0 + np.exp(-xi))])
