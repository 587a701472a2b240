"""Pneumatic spring (eq. 3.15-3.17): force law, rate, energy, pressures and the inverse."""
import math

import numpy as np
import pytest

from model_cases import rig
from vsm_control.model import params as P
from vsm_control.model import spring as S


@pytest.fixture(scope="module")
def sp():
    return rig().spring


@pytest.fixture(scope="module")
def asym():
    p = P.load_params()
    return p.derive({"spring": {"chamber_a": {"p0": 2.0e5, "V0": 1.3e-5},
                                "chamber_b": {"p0": 1.2e5, "V0": 1.8e-5}}}).spring


def test_reduces_to_eq_3_17(sp):
    q = np.linspace(-0.99, 0.99, 41) * sp.d0
    eq317 = sp.c0 * ((sp.d0 + q) ** -sp.kappa - (sp.d0 - q) ** -sp.kappa)
    assert np.allclose(S.spring_force(sp, q), eq317, rtol=1e-13, atol=1e-12)
    assert S.spring_force(sp, 0.0) == 0.0
    assert np.allclose(S.spring_force(sp, q), -S.spring_force(sp, -q), rtol=1e-13)  # point symmetric
    assert np.all(S.spring_force(sp, q[q > 0]) < 0)  # extended spring pulls (eq. 3.17 sign)


@pytest.mark.parametrize("which", ["sym", "asym"])
def test_rate_and_energy_against_finite_differences(sp, asym, which):
    s = sp if which == "sym" else asym
    q = np.linspace(-0.95, 0.95, 39) * s.d0
    h = 1e-9
    fd_rate = (S.spring_force(s, q + h) - S.spring_force(s, q - h)) / (2 * h)
    rate = S.spring_rate(s, q)
    assert np.all(rate < 0)
    assert np.max(np.abs(rate - fd_rate) / np.abs(rate)) < 1e-6
    fd_e = (S.spring_energy(s, q + h) - S.spring_energy(s, q - h)) / (2 * h)
    assert np.allclose(fd_e, -S.spring_force(s, q), rtol=1e-6, atol=1e-6)  # de/dq = -F
    assert S.spring_energy(s, 0.0) == 0.0
    assert np.allclose(S.spring_stiffness(s, q), -rate)


@pytest.mark.parametrize("which", ["sym", "asym"])
def test_pressures(sp, asym, which):
    s = sp if which == "sym" else asym
    p_a, p_b = S.chamber_pressures(s, 0.0)
    assert p_a == pytest.approx(s.p0_a) and p_b == pytest.approx(s.p0_b)
    q = np.linspace(-0.9, 0.9, 19) * s.d0
    p_a, p_b = S.chamber_pressures(s, q)
    assert np.allclose(s.area * (p_a - p_b), S.spring_force(s, q), rtol=1e-12, atol=1e-10)
    assert np.all(np.diff(p_a) < 0) and np.all(np.diff(p_b) > 0)   # a expands, b compresses on extension
    # isentropic law eq. 3.15 for chamber b
    assert np.allclose(p_b, s.p0_b * (s.V0_b / (s.area * (s.d_b - q))) ** s.kappa, rtol=1e-12)


@pytest.mark.parametrize("which", ["sym", "asym"])
def test_inverse_round_trip_up_to_stroke_ends(sp, asym, which):
    s = sp if which == "sym" else asym
    q = np.concatenate([np.linspace(-0.9999, 0.9999, 201) * s.d0, [-0.999999 * s.d0, 0.999999 * s.d0, 0.0]])
    f = S.spring_force(s, q)
    back = S.spring_deflection(s, f)
    gap = np.minimum(s.d_a + q, s.d_b - q)
    assert np.all(np.abs(back - q) <= 1e-9 * gap + 1e-18)
    # forces from 1 mN to 1 MN, both signs, scalar and vectorised paths agree
    forces = np.concatenate([-np.logspace(-3, 6, 60), np.logspace(-3, 6, 60)])
    qv = S.spring_deflection(s, forces)
    for fi, qi in zip(forces[::7], qv[::7]):
        assert s.law.deflection(float(fi)) == pytest.approx(qi, rel=1e-12, abs=1e-14 * s.d0)
    assert np.all((qv > -s.d_a) & (qv < s.d_b))
    assert np.allclose(S.spring_force(s, qv), forces, rtol=1e-9, atol=1e-9)


def test_out_of_range_and_nan_raise(sp):
    for bad in (sp.d0, -sp.d0, 0.02, float("nan")):
        with pytest.raises(ValueError):
            S.spring_force(sp, bad)
    with pytest.raises(ValueError):
        S.spring_deflection(sp, float("inf"))


def test_deflection_limits(sp):
    lim = rig().limits
    q_lo, q_hi = S.deflection_limits(sp, lim)
    assert q_lo >= -lim.max_spring_stroke and q_hi <= lim.max_spring_stroke
    # the 10 bar limit binds first for p0 = 1 atm: compressed chamber exactly at 1e6 Pa
    assert max(S.chamber_pressures(sp, q_hi)) == pytest.approx(lim.max_chamber_pressure, rel=1e-12)
    assert max(S.chamber_pressures(sp, q_lo)) == pytest.approx(lim.max_chamber_pressure, rel=1e-12)
    expected = sp.d0 * (1 - (sp.p0 / lim.max_chamber_pressure) ** (1 / sp.kappa))
    assert q_hi == pytest.approx(expected, rel=1e-12)


def test_spring_rate_at_zero(sp):
    # k(0) = 2 kappa c0 / d0^(kappa+1) = 2 kappa p0 A / d0
    assert -S.spring_rate(sp, 0.0) == pytest.approx(2 * sp.kappa * sp.p0 * sp.area / sp.d0, rel=1e-12)
    assert math.isclose(sp.law.q_inflection, 0.0, abs_tol=1e-18)
