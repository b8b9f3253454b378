"""Definition 1 (Eq. 54): both saturations, their constants, and the inequalities
on a grid."""

import numpy as np
import pytest

from manipctl.control.saturation import Saturation


@pytest.mark.parametrize("kind", ["tanh", "flat"])
@pytest.mark.parametrize("level", [0.05, 0.1, 1.0])
def test_definition_1_on_a_grid(kind, level):
    sat = Saturation(kind, level)
    R = 8 * level
    c = sat.constants(R)
    phi = np.concatenate([-np.geomspace(1e-6, R, 2000), np.geomspace(1e-6, R, 2000)])
    s = sat(phi)
    S = sat.potential(phi)
    # 1. S > 0 away from 0, S(0) = 0
    assert np.all(S > 0) and sat.potential(0.0) == 0.0
    # 2. s strictly increasing where not saturated, and flat beyond gamma for "flat"
    order = np.argsort(phi)
    ds = np.diff(s[order])
    inside = np.abs(phi[order][1:]) < min(sat.gamma, R) * (1 - 1e-9)
    assert np.all(ds[inside] > 0)
    if kind == "flat":
        far = np.abs(phi) >= level
        assert np.allclose(np.abs(s[far]), sat.s_max, rtol=0, atol=1e-15)
    else:
        assert np.all(np.abs(s) < sat.s_max)
    # 3. Eq. 54: d_bar s^2 >= phi s >= d s^2 > 0 and S >= c_bar s^2
    tol = 1e-12
    assert np.all(c["d_bar"] * s**2 >= phi * s * (1 - tol))
    assert np.all(phi * s >= c["d"] * s**2 * (1 - tol))
    assert np.all(c["d"] * s**2 > 0)
    assert np.all(S >= c["c_bar"] * s**2 * (1 - 1e-9))
    # ... and the constants are tight: each is approached on the grid
    r = phi / s
    assert r.min() == pytest.approx(c["d"], rel=1e-4)
    assert r.max() == pytest.approx(c["d_bar"], rel=1e-9)
    assert (S / s**2).min() == pytest.approx(c["c_bar"], rel=1e-4)


def test_stability_md_numbers():
    c = Saturation("tanh", 0.1).constants(0.8)
    assert (c["c_bar"], c["d"]) == (0.5, 1.0)
    assert c["d_bar"] == pytest.approx(8.0, rel=1e-6)


def test_potential_is_the_integral():
    for kind in ("tanh", "flat"):
        sat = Saturation(kind, 0.2)
        x = np.linspace(-1, 1, 20001)
        S_num = np.concatenate([[0], np.cumsum(0.5 * (sat(x[1:]) + sat(x[:-1])) * np.diff(x))])
        S_num -= S_num[10000]
        assert np.allclose(S_num, sat.potential(x), atol=1e-8)


@pytest.mark.parametrize(
    "kind,level,field",
    [
        ("linear", 0.1, "saturation"),
        ("tanh", 0.0, "level"),
        ("flat", -1, "level"),
        ("tanh", float("nan"), "level"),
    ],
)
def test_breaking_definition_1_is_refused(kind, level, field):
    with pytest.raises(ValueError) as info:
        Saturation(kind, level)
    assert str(info.value).startswith(f"{field}:")
