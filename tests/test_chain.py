"""The O(n) recursive kernels of robots/chain.py against Pinocchio and against the
polarization kernels (tests/chain_oracle.py), at 50 random states on the two-link
URDF, the UR5, the Panda and the fixed-joint test arm; Property 2 of the recursive
C; the one-pass Y theta and Y^T s against the explicit regressor; no allocation."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import chain_oracle  # the first (polarization) kernels, kept as the tests' oracle
from manipctl import kernel_types as kt

NAMES = ["two-link", "ur5", "panda", "fixed-middle"]
TOL = 1e-10


def close(a, b, tol=TOL):
    """|a - b| <= tol, relative to the size of b where it exceeds 1."""
    a, b = np.asarray(a), np.asarray(b)
    return float(np.abs(a - b).max()) <= tol * max(1.0, float(np.abs(b).max()))


def states(n, count=50, seed=7):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, n)
        dq, dqr, ddqr, u = rng.normal(scale=2.0, size=(4, n))
        yield q, dq, dqr, ddqr, u


def oracle(r, slot, *args, shape):
    out = np.empty(shape)
    chain_oracle.ORACLES[slot](*args, r.kernel_params(), out)
    return out


@pytest.mark.parametrize("name", NAMES)
def test_dynamics_against_pinocchio(robots, name):
    """ABA (with the damping Pinocchio ignores), RNEA bias, CRBA M, the Christoffel C
    and the Slotine-Li regressor with dq_r != dq (by polarization of Pinocchio's
    joint torque regressor)."""
    r = robots[name]
    model = r._pin_model
    data = model.createData()
    n = r.n
    D = np.diag(r.damping(np.zeros(n)))
    for q, dq, dqr, ddqr, u in states(n):
        assert close(r.forward_dynamics(q, dq, u), pin.aba(model, data, q, dq, u - D * dq))
        assert close(r.bias(q, dq), pin.rnea(model, data, q, dq, np.zeros(n)) + D * dq)
        M = pin.crba(model, data, q)
        assert close(r.inertia(q), np.triu(M) + np.triu(M, 1).T)
        assert close(r.coriolis(q, dq), pin.computeCoriolisMatrix(model, data, q, dq))
        Yp = pin.computeJointTorqueRegressor(model, data, q, dq + dqr, np.zeros(n))
        Ym = pin.computeJointTorqueRegressor(model, data, q, dq - dqr, np.zeros(n))
        Ya = pin.computeJointTorqueRegressor(model, data, q, np.zeros(n), ddqr)
        Y = r.regressor(q, dq, dqr, ddqr)
        assert close(Y[:, : 10 * n], 0.25 * (Yp - Ym) + Ya)
        assert np.array_equal(Y[:, 10 * n :], np.diag(dqr))


@pytest.mark.parametrize("name", NAMES)
def test_kernels_against_the_polarization_oracles(robots, name):
    """Every recursive model kernel equals the old world-frame Newton-Euler kernels
    (column by column, by polarization); d/dt Y_k in closed form against the
    oracle's central difference (whose own error is about 1e-9)."""
    r = robots[name]
    n, m = r.n, r.m
    for q, dq, dqr, ddqr, u in states(n):
        assert close(r.inertia(q), oracle(r, kt.INERTIA, q, shape=(n, n)))
        assert close(r.coriolis(q, dq), oracle(r, kt.CORIOLIS, q, dq, shape=(n, n)))
        assert close(r.gravity(q), oracle(r, kt.GRAVITY, q, shape=n))
        assert close(r.fkine(q), oracle(r, kt.FKINE, q, shape=m))
        assert close(r.jacobian(q), oracle(r, kt.JACOBIAN, q, shape=(m, n)))
        Y = r.regressor(q, dq, dqr, ddqr)
        assert close(Y, oracle(r, kt.REGRESSOR, q, dq, dqr, ddqr, shape=Y.shape))
        Z = r.gravity_regressor(q)
        assert close(Z, oracle(r, kt.GRAVITY_REGRESSOR, q, shape=Z.shape))
        Yk = r.kinematic_regressor(q, dq)
        assert close(Yk, oracle(r, kt.KINEMATIC_REGRESSOR, q, dq, shape=Yk.shape))
        W = r.kinematic_regressor_dot(q, dq, u)
        assert close(W, oracle(r, kt.KINEMATIC_REGRESSOR_DOT, q, dq, u, shape=W.shape), 1e-7)
        # Ĵ(q, theta_k) and its rate in one sweep: Y_k(q, e_j) theta_k and
        # Ydot_k(q, dq; e_j) theta_k + Y_k(q, e_j) theta_k', column by column
        thk = r.kinematic_params * (1 + 0.2 * np.sin(np.arange(r.p_k)))
        dthk = np.cos(np.arange(r.p_k))
        Jh, Jd = r.estimated_jacobian(q, dq, thk, dthk)
        E = np.eye(n)
        assert close(Jh, np.column_stack([r.kinematic_regressor(q, e) @ thk for e in E]))
        assert close(Jd, np.column_stack([r.kinematic_regressor_dot(q, dq, e) @ thk
                                          + r.kinematic_regressor(q, e) @ dthk for e in E]))  # fmt: skip
        # and the closed form is the derivative (Richardson-extrapolated difference)
        def yk(h, q=q, dq=dq, u=u):
            return r.kinematic_regressor(q + h * dq, u)

        h = 1e-3
        d1 = (yk(h) - yk(-h)) / (2 * h)
        d2 = (yk(h / 2) - yk(-h / 2)) / h
        assert close(W, (4 * d2 - d1) / 3, 1e-8)


@pytest.mark.parametrize("name", NAMES)
def test_property_2_and_christoffel_symmetry(robots, name):
    """The recursive C is Christoffel's: C(q, u) w = C(q, w) u, and Mdot = C + C^T,
    so Mdot - 2 C is skew (Property 2). Mdot along dq by a Richardson-extrapolated
    difference (error about 1e-10)."""
    r = robots[name]
    for q, dq, dqr, _, _ in states(r.n):
        assert close(r.coriolis(q, dq) @ dqr, r.coriolis(q, dqr) @ dq)

        def M(h, q=q, dq=dq):
            return r.inertia(q + h * dq)

        h = 1e-3
        Md = (4 * (M(h / 2) - M(-h / 2)) / h - (M(h) - M(-h)) / (2 * h)) / 3
        C = r.coriolis(q, dq)
        assert close(Md, C + C.T, 1e-8)
        S = Md - 2 * C
        assert close(S, -S.T, 1e-8)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("base", [False, True])
def test_one_pass_products(robots, name, base):
    """Y theta (one bilinear Newton-Euler pass with the inertias of theta) and Y^T s
    (one more pass) equal the explicit regressor's products, for estimates far from
    physical (random theta) and in the base parameters."""
    r = robots[name].parametrized("base") if base else robots[name]
    rng = np.random.default_rng(11)
    for q, dq, dqr, ddqr, _ in states(r.n):
        theta = rng.normal(size=r.p_d)
        s = rng.normal(size=r.n)
        Y = r.regressor(q, dq, dqr, ddqr)
        tau, w = r.regressor_products(q, dq, dqr, ddqr, theta, s)
        assert close(tau, Y @ theta)
        assert close(w, Y.T @ s)
    # with the robot's own parameters, Y theta is the inverse dynamics
    q, dq, dqr, ddqr, _ = next(states(r.n, seed=3))
    tau, _ = r.regressor_products(q, dq, dqr, ddqr, r.dynamic_params, dq)
    C = r.coriolis(q, dq)
    expect = r.inertia(q) @ ddqr + (C + r.damping(q)) @ dqr + r.gravity(q)
    assert close(tau, expect)


def test_the_two_link_closed_forms_keep_their_numbers():
    """The two-link arm's new kernels come from its closed forms: forward
    dynamics equals the solve of Eq. 3 with its M, C, D, g; the products equal Y theta
    and Y^T s of Example 2 exactly (the same sums in the same order)."""
    import manipctl as mc

    arm = mc.TwoLinkArm()
    rng = np.random.default_rng(0)
    for q, dq, dqr, ddqr, u in states(2):
        b = u - (arm.coriolis(q, dq) + arm.damping(q)) @ dq - arm.gravity(q)
        assert close(arm.forward_dynamics(q, dq, u), np.linalg.solve(arm.inertia(q), b), 1e-12)
        assert close(arm.bias(q, dq), arm.inverse_dynamics(q, dq, np.zeros(2)), 1e-14)
        Y = arm.regressor(q, dq, dqr, ddqr)
        theta, s = rng.normal(size=(2, 7))[0], rng.normal(size=2)
        tau, w = arm.regressor_products(q, dq, dqr, ddqr, theta, s)
        assert np.array_equal(tau, [sum(Y[i, j] * theta[j] for j in range(7)) for i in range(2)])
        assert np.array_equal(w, [Y[0, j] * s[0] + Y[1, j] * s[1] for j in range(7)])
        thk, dthk = rng.normal(size=(2, 2))
        Jh, Jd = arm.estimated_jacobian(q, dq, thk, dthk)
        for j, e in enumerate(np.eye(2)):
            Yk, W = arm.kinematic_regressor(q, e), arm.kinematic_regressor_dot(q, dq, e)
            assert np.array_equal(Jh[:, j], [Yk[i, 0] * thk[0] + Yk[i, 1] * thk[1] for i in range(2)])
            assert np.array_equal(Jd[:, j], [(W[i, 0] * thk[0] + Yk[i, 0] * dthk[0])
                                             + (W[i, 1] * thk[1] + Yk[i, 1] * dthk[1])
                                             for i in range(2)])  # fmt: skip


def test_scratch_is_private_and_kinematics_are_shared(robots):
    """Each loop gets its own copy of the parameters (the scratch lives there), and
    the kernels of one q share one forward-kinematics sweep: a cached sweep never
    leaks into another q."""
    r = robots["panda"]
    p1, p2 = r.kernel_params(), r.kernel_params()
    assert p1 is not p2 and not np.shares_memory(p1, p2)
    q1, q2 = np.full(7, 0.3), np.full(7, -0.4)
    M = np.empty((7, 7))
    r.kernels[kt.INERTIA](q1, p1, M)
    g = np.empty(7)
    r.kernels[kt.GRAVITY](q2, p1, g)  # another q through the same scratch
    assert close(g, oracle(r, kt.GRAVITY, q2, shape=7))
    r.kernels[kt.INERTIA](q1, p1, M)
    assert close(M, oracle(r, kt.INERTIA, q1, shape=(7, 7)))


PROBE = Path(__file__).parent / "nrt_probe.py"


def test_no_law_or_model_kernel_allocates():
    """NRT allocation counts over 1000 and 3000 calls from a compiled loop of every
    model kernel (two-link, Panda, Panda in base parameters) and of every law (each
    shipped scenario's, ten on the Panda, the visual law on a 3-joint arm): the count
    is the constant of passing the arrays, never the calls. The control, the
    allocating polarization regressor in the same probe, must grow with the calls,
    or the probe could not see an allocation at all."""
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    out = subprocess.run([sys.executable, str(PROBE), "--control"], capture_output=True,
                         text=True, env=env, check=True).stdout  # fmt: skip
    rows = {line.split()[0]: tuple(map(int, line.split()[1:])) for line in out.splitlines()}
    laws = [k for k in rows if k.startswith("law:")]
    models = [k for k in rows if k.startswith("model:")]
    assert len(models) == 3 * 14 and len(laws) >= 30, sorted(rows)
    for name in laws + models:
        a, b = rows[name]
        assert a == b and a < 20, (name, a, b)  # a constant: the call, not the steps
    a, b = rows["control:oracle-regressor"]
    assert b - a >= 2000, (a, b)  # grows by at least one allocation per call


def _returns_an_array(ty) -> bool:
    from numba import types

    if isinstance(ty, types.Array):
        return True
    return isinstance(ty, types.BaseTuple) and any(_returns_an_array(t) for t in ty.types)


def test_no_kernel_without_reference_counting_returns_an_array():
    """A function compiled with ``_nrt=False`` that returns an array to a caller with
    reference counting hands over a reference it never took: the caller frees the
    memory while it is still in use (docs/architecture.md). Every such function of
    manipctl compiled by a run of each shipped scenario's law (0.05 s) returns none."""
    import importlib
    import pkgutil

    from numba.core.registry import CPUDispatcher

    import manipctl
    from manipctl.scenarios import builtin_names, load_scenario
    from manipctl.scenarios.runner import simulate_scenario

    for name in builtin_names():
        simulate_scenario(load_scenario(name), t_final=0.05)
    checked = []
    for info in pkgutil.walk_packages(manipctl.__path__, "manipctl."):
        if info.name.endswith("__main__") or info.name in ("manipctl.fileformat", "manipctl.formats",
                                                                       "manipctl.control.layout"):
            continue  # runs the CLI; deprecated aliases (they warn on import, test_names.py)
        module = importlib.import_module(info.name)
        for attr, obj in vars(module).items():
            if not isinstance(obj, CPUDispatcher) or obj.__module__ != info.name:
                continue
            opts = obj.targetoptions
            if opts.get("_nrt", True) or opts.get("inline", "never") == "always":
                continue
            for sig, res in obj.overloads.items():
                checked.append(attr)
                assert not _returns_an_array(res.signature.return_type), (info.name, attr, sig)
    assert len(set(checked)) >= 20, sorted(set(checked))  # the laws, models and helpers


def test_the_inverse_dynamics_kernel_is_one_pass_of_m_ddq_plus_bias(robots):
    """INVERSE_DYNAMICS (one Newton-Euler pass with the accelerations on a chain, the
    closed forms on the two-link arm) is M(q) ddq + bias(q, dq), the rotor inertia and
    the dry friction included, and forward dynamics inverts it."""
    import manipctl as mc
    from manipctl import kernel_types as kt
    from manipctl.robots.urdf import UrdfRobot

    arms = [mc.TwoLinkArm(), *robots.values(), UrdfRobot.from_example("fr3"),
            robots["panda"].with_friction(coulomb=0.4, viscous=0.2, armature=0.1, stribeck=0.1)]  # fmt: skip
    for r in arms:
        out = np.empty(r.n)
        for q, dq, _, ddq, _ in states(r.n, count=20):
            r.kernels[kt.INVERSE_DYNAMICS](q, dq, ddq, r.kernel_params(), out)
            assert close(out, r.inertia(q) @ ddq + r.bias(q, dq), 1e-12)
            assert close(r.forward_dynamics(q, dq, out), ddq, 1e-9)
