"""The tests' own implementations of the chapter's two-link formulas, written out
again from Example 2 and Example 4 (never imported from manipctl), shared by the
test files that recompute torques and updates by hand."""

import math

import numpy as np


def regressor_by_hand(q, dq, dqr, ddqr):
    """Example 2 written out again: Y (2, 7) with Y theta = M ddq_r + C dq_r + D dq_r + g."""
    c1, c2, s2, c12 = math.cos(q[0]), math.cos(q[1]), math.sin(q[1]), math.cos(q[0] + q[1])
    return np.array(
        [
            [
                ddqr[0],
                ddqr[1],
                c2 * (2 * ddqr[0] + ddqr[1]) - s2 * (dq[1] * dqr[0] + (dq[0] + dq[1]) * dqr[1]),
                dqr[0],
                0.0,
                c1,
                c12,
            ],
            [0.0, ddqr[0] + ddqr[1], c2 * ddqr[0] + s2 * dq[0] * dqr[0], 0.0, dqr[1], 0.0, c12],
        ]
    )


def gravity_regressor_by_hand(q):
    """Example 4: Z (2, 2) with Z phi = g(q)."""
    c12 = math.cos(q[0] + q[1])
    return np.array([[math.cos(q[0]), c12], [0.0, c12]])
