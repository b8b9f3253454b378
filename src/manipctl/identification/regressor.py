"""The stacked regressor of many samples (compiled): the matrix that excitation
design and estimation both read."""

from __future__ import annotations

import numpy as np

from .. import kernel_types as kt


# --- the stacked regressor, compiled -------------------------------------------------
@kt.kernel(
    kt.types.void(
        kt.types.FunctionType(kt.REGRESSOR_SIG), kt.mat, kt.mat, kt.mat, kt.vec, kt.mat
    ),
    cache=True,
)
def _stack(regressor, Q, dQ, ddQ, p, out):
    """out[k n : (k + 1) n] = Y(q_k, dq_k, dq_k, ddq_k) for every sample k."""
    n = Q.shape[1]
    for k in range(Q.shape[0]):
        regressor(Q[k], dQ[k], dQ[k], ddQ[k], p, out[k * n : (k + 1) * n])


def stacked_regressor(robot, q, dq, ddq) -> np.ndarray:
    """The regressors at N samples stacked sample by sample: (N n, p_d).

    ``stacked_regressor(r, q, dq, ddq) @ r.dynamic_params`` is the inverse dynamics
    of every sample, ``u.ravel()`` of the torques that produce ddq at (q, dq).
    """
    q, dq, ddq = (np.ascontiguousarray(a, dtype=float) for a in (q, dq, ddq))
    out = np.empty((q.shape[0] * robot.n, robot.p_d))
    _stack(
        kt.pointer(robot.kernels[kt.REGRESSOR], kt.REGRESSOR_SIG),
        q, dq, ddq, robot.kernel_params(), out,
    )  # fmt: skip
    return out


