"""Slotine-Li on the Panda: one Python-level controller evaluation
(``Controller.law``: u and theta^' of Eq. 46-47 with the 77-parameter regressor)
against the same in NumPy + Pinocchio (the regressor by polarization of
``computeJointTorqueRegressor``), from the same state and gains. The 1 kHz loops,
the step API, batches and sweeps are in ``real_arms.py``."""

from __future__ import annotations

import statistics
import time

import numpy as np

from real_arms import numpy_pinocchio, setup


def main():
    r, ref, ctrl, Ks = setup("panda")
    n = r.n
    law, _ = numpy_pinocchio(r, Ks, 5.0, 1e-12)
    q, dq = ref(0)[:n], ref(0)[n : 2 * n]
    theta = ctrl.z0.copy()
    x = np.zeros(3)
    ctrl.law(0.0, q, dq, x, x, theta, ref(0.0))
    a, b = [], []
    for _ in range(2000):
        t0 = time.perf_counter()
        u1, dz1 = ctrl.law(0.3, q, dq, x, x, theta, ref(0.3))
        a.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        u2, dz2 = law(0.3, q, dq, theta, ref)
        b.append(time.perf_counter() - t0)
    ta, tb = statistics.median(a), statistics.median(b)
    print(
        f"Panda Slotine-Li, one Controller.law call: manipctl {1e6 * ta:.1f} us, "
        f"NumPy + Pinocchio {1e6 * tb:.1f} us, ratio {tb / ta:.1f}x "
        f"(|du| = {np.abs(u1 - u2).max():.1e}; target <= 30 us)"
    )


if __name__ == "__main__":
    main()
