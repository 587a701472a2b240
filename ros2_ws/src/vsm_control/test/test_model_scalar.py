"""The 1-D scalar solvers of the inverse problem on their own: bracketing, convergence, every
local minimum, the curvature check (a stationary maximum is never a minimum)."""
import math

import numpy as np
import pytest

from vsm_control.model.quasistatic import scalar as S


def _counting(fun):
    calls = []

    def wrapped(x):
        calls.append(x)
        return fun(x)
    return wrapped, calls


def _wiggle(x):
    # cos(3x) + 0.1 x²: local minima near x = ±1.02 and ±3.07 (known to 1e-12 by Newton below)
    return math.cos(3 * x) + 0.1 * x * x, -3 * math.sin(3 * x) + 0.2 * x, -9 * math.cos(3 * x) + 0.2


def _newton_min(fun, x):
    for _ in range(50):
        _, g, c = fun(x)
        x -= g / c
    return x


def test_rtsafe_brackets_and_converges():
    fun = lambda x: (x ** 3 - 2.0, 3 * x * x, 6 * x)  # noqa: E731
    x, val, it = S.rtsafe(fun, 0.0, 0.0, 2.0, 2.0, *fun(2.0)[:2], 1e-12, d2=fun(2.0)[2])
    root = 2.0 ** (1 / 3)
    assert abs(x - root) < 1e-11 and it < 12
    # a start outside the bracket's safe region: bisection keeps it inside [lo, hi]
    x, _, _ = S.rtsafe(fun, 0.0, 0.5, 3.0, 0.5, *fun(0.5)[:2], 1e-12, d2=fun(0.5)[2])
    assert abs(x - root) < 1e-11


def test_global_minimize_finds_every_local_minimum():
    fun, calls = _counting(_wiggle)
    minima, evals = S.global_minimize(fun, -4.0, 4.0)
    expected = sorted(_newton_min(_wiggle, x0) for x0 in (-3.0, -1.0, 1.0, 3.0))
    assert len(minima) == 4 and evals == len(calls)
    for (x, v), xe in zip(minima, expected):
        assert x == pytest.approx(xe, abs=1e-9)
        assert v == pytest.approx(_wiggle(xe)[0], abs=1e-12)
    best = min(minima, key=lambda m: m[1])
    assert abs(best[0]) == pytest.approx(1.0244150390, abs=1e-9)  # the global pair ±1.02


def test_global_minimize_end_minima_and_seeds_only_speed_it_up():
    fun = lambda x: (x, 1.0, 0.0)  # noqa: E731  monotone: the left end
    minima, _ = S.global_minimize(fun, -2.0, 5.0)
    assert minima == [(-2.0, -2.0)]
    cold, n_cold = S.global_minimize(_wiggle, -4.0, 4.0)
    warm, n_warm = S.global_minimize(_wiggle, -4.0, 4.0, seeds=[m[0] for m in cold])
    assert [m[0] for m in warm] == pytest.approx([m[0] for m in cold], abs=1e-9)
    assert n_warm <= n_cold + len(cold)


def test_curvature_check_never_returns_a_maximum():
    # -x² on [-1, 1] with a sample exactly at the stationary point 0 (a maximum): not a minimum
    fun = lambda x: (-x * x, -2 * x, -2.0)  # noqa: E731
    minima, _ = S.global_minimize(fun, -1.0, 1.0, seeds=[0.0, -1.0, 1.0])
    assert sorted(x for x, _ in minima) == [-1.0, 1.0]
    # x⁴ - x²: a maximum at 0 between two minima at ±1/sqrt(2); started at the maximum
    fun = lambda x: (x ** 4 - x * x, 4 * x ** 3 - 2 * x, 12 * x * x - 2)  # noqa: E731
    minima, _ = S.global_minimize(fun, -2.0, 2.0, seeds=[0.0])
    assert [x for x, _ in minima] == pytest.approx([-math.sqrt(0.5), math.sqrt(0.5)], abs=1e-9)
    assert all(v == pytest.approx(-0.25, abs=1e-12) for _, v in minima)


def test_hidden_stationary_point_detects_a_dip_between_samples():
    # f' = (x - 0.4)(x - 0.6) + small: positive at both ends, negative between 0.4 and 0.6
    g = lambda x: ((x - 0.4) * (x - 0.6), 2 * x - 1.0)  # noqa: E731
    xm = S.hidden_stationary_point(0.0, *g(0.0), 1.0, *g(1.0))
    assert xm is not None and 0.4 < xm < 0.6
    # a slope that only rises: nothing hidden
    g = lambda x: (x - 0.3, 1.0)  # noqa: E731
    assert S.hidden_stationary_point(0.0, *g(0.0), 1.0, *g(1.0)) is None


def test_convex_min_reuses_history():
    fun = lambda x: ((x - 0.3) ** 2 + 1.0, 2 * (x - 0.3), 2.0)  # noqa: E731
    hist = [(x, *fun(x)) for x in (-1.0, 0.0, 1.0)]
    x, v = S.convex_min(fun, hist, -1.0, 1.0, fun(-1.0), fun(1.0), 1e-14)
    assert x == pytest.approx(0.3, abs=1e-7) and v == pytest.approx(1.0, abs=1e-13)


@pytest.mark.parametrize("seed", [11, 12])
def test_random_sums_of_bumps_against_brute_force(seed):
    # smooth 1-D objectives of the kind the solver meets (sums of a few smooth terms)
    rng = np.random.default_rng(seed)
    print("seed", seed)
    for _ in range(40):
        c = rng.uniform(-1, 1, 3)
        w = rng.uniform(0.5, 2.0, 3)
        a = rng.uniform(0.2, 1.0, 3)

        def fun(x):
            v = d1 = d2 = 0.0
            for ci, wi, ai in zip(c, w, a):
                e = math.exp(-((x - ci) / wi) ** 2)
                v += 0.3 * x * x - ai * e
                d1 += 0.6 * x + ai * e * 2 * (x - ci) / wi ** 2
                d2 += 0.6 + ai * e * (2 / wi ** 2 - 4 * (x - ci) ** 2 / wi ** 4)
            return v, d1, d2

        minima, _ = S.global_minimize(fun, -3.0, 3.0)
        best = min(v for _, v in minima)
        grid = min(fun(x)[0] for x in np.linspace(-3, 3, 6001))
        assert best <= grid + 1e-9
