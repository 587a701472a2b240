"""The demo's energy budget (vsm_bringup.demo.energy) against analytic cases.

A linear spring k held at fixed leg length while its actuator cycles: q_a = A sin(wt), q_f = -q_a,
spring force F = -k q_f (pushes when compressed), so P = F v_a = k q_f dq_f/dt = dE/dt with
E = k q_f^2 / 2. Over one period the spring stores and returns 2 * kA^2/2 = kA^2, the actuator
delivers W+ = kA^2 and takes back W- = -kA^2, its peak power is kA^2 w / 2; with rigid legs and the
ankle still the rigid equivalent is zero. A second case: a constant load f moved at constant rate
gives rigid work f * dx exactly."""
import math

import numpy as np
import pytest

from vsm_bringup.demo.energy import energy_budget, smooth, spring_energy
from vsm_control.model.params import load_params

K = 2.0e4          # [N/m]
A = 2.0e-3         # [m]
W = 2 * math.pi    # [rad/s], one period per second


def _cycle(n=20001, periods=1.0):
    t = np.linspace(0.0, periods * 2 * math.pi / W, n)
    q_a = A * np.sin(W * t)
    v_a = A * W * np.cos(W * t)
    q_f = -q_a
    force = -K * q_f
    tau = np.stack([force, np.zeros_like(t), np.zeros_like(t)], axis=1)
    v = np.stack([v_a, np.zeros_like(t), np.zeros_like(t)], axis=1)
    return t, tau, v, 0.5 * K * q_f ** 2


def test_linear_spring_cycle_numbers():
    t, tau, v, e = _cycle()
    b = energy_budget(t, tau, v, e, load=np.zeros((len(t), 2)), setpoint=np.zeros((len(t), 2)))
    ka2 = K * A ** 2                        # 0.08 J
    assert b["spring_energy_stored_J"] == pytest.approx(ka2, rel=1e-6)
    assert b["spring_energy_returned_J"] == pytest.approx(ka2, rel=1e-6)
    assert b["actuator_work_positive_J"] == pytest.approx(ka2, rel=1e-6)
    assert b["actuator_work_negative_J"] == pytest.approx(-ka2, rel=1e-6)
    assert abs(b["actuator_work_net_J"]) < 1e-9
    assert b["peak_actuator_power_W"][0] == pytest.approx(ka2 * W / 2, rel=1e-6)     # 0.2513 W
    assert b["peak_actuator_power_W"][1:] == [0.0, 0.0]
    assert b["rigid_work_positive_J"] == 0.0 and b["rigid_peak_power_W"] == 0.0


def test_smoothing_keeps_a_smooth_cycle_and_removes_noise():
    """With noise (force 5 N std, spring energy 2 mJ std, at 50 Hz, seeded) the unsmoothed spring
    energy's increments add up to more than stored; a 0.1 s window (5 % of the 2 s period) brings the
    budget within 3 % of kA^2 = 0.08 J."""
    seed = 15
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    t, tau, v, e = _cycle(n=101, periods=1.0)
    t = t * 2.0                              # 2 s period at 50 Hz
    v = v / 2.0
    tau_noisy = tau + rng.normal(0.0, 5.0, tau.shape) * np.array([1.0, 0.0, 0.0])
    e_noisy = e + rng.normal(0.0, 2e-3, e.shape)
    b = energy_budget(t, tau_noisy, v, e_noisy, window=0.1)
    ka2 = K * A ** 2
    for key in ("spring_energy_stored_J", "spring_energy_returned_J", "actuator_work_positive_J"):
        assert b[key] == pytest.approx(ka2, rel=0.03), key
    raw = energy_budget(t, tau_noisy, v, e_noisy, window=0.0)
    assert raw["spring_energy_stored_J"] > 1.1 * ka2       # the noise's increments add up without smoothing


def test_rigid_equivalent_of_a_constant_load_at_constant_rate():
    t = np.linspace(0.0, 2.0, 201)
    x = np.stack([0.1 * t, np.zeros_like(t)], axis=1)       # 0.2 rad in 2 s
    f = np.tile([5.0, 0.0], (len(t), 1))                     # [Nm]
    zeros3 = np.zeros((len(t), 3))
    b = energy_budget(t, zeros3, zeros3, np.zeros(len(t)), load=f, setpoint=x)
    assert b["rigid_work_positive_J"] == pytest.approx(1.0, rel=1e-9)     # 5 Nm * 0.2 rad
    assert b["rigid_peak_power_W"] == pytest.approx(0.5, rel=1e-9)


def test_spring_energy_is_the_spring_laws_potential():
    """de/dq = -F: a finite difference of the summed energy against the three laws' forces."""
    params = load_params()
    q = np.array([[0.002, -0.003, 0.001]])
    h = 1e-7
    e0 = spring_energy(params, q)[0]
    for i, law in enumerate(params.laws):
        dq = np.zeros((1, 3))
        dq[0, i] = h
        de = (spring_energy(params, q + dq)[0] - spring_energy(params, q - dq)[0]) / (2 * h)
        assert de == pytest.approx(-law.force(q[0, i]), rel=1e-6)
    assert e0 > 0.0
    assert math.isnan(spring_energy(params, [[0.02, 0.0, 0.0]])[0])     # beyond the 15 mm chamber


def test_smooth_is_a_centred_average():
    t = np.arange(11) * 0.1
    y = np.arange(11, dtype=float)
    np.testing.assert_allclose(smooth(t, y, 0.2)[1:-1], y[1:-1])        # linear: unchanged inside


def test_demo_report_carries_the_budget_beside_the_thesis_figure():
    """report.add_energy_budgets on demo rows (the CSV's columns): a 5 Nm load moved 0.2 rad in 2 s
    with the actuators still gives rigid work 1 J and no actuator work; the table names the thesis's
    1185 W."""
    from vsm_bringup.demo import report

    params = load_params()
    rows = [{"time": 0.02 * i, "setpoint_pitch": 0.1 * 0.02 * i, "setpoint_roll": 0.0, "load_torque_pitch": 5.0,
             "load_torque_roll": 0.0, **{f"measured_leg_force_{j}": 50.0 for j in (1, 2, 3)},
             **{f"measured_v_a_{j}": 0.0 for j in (1, 2, 3)}, **{f"measured_q_f_{j}": -0.001 for j in (1, 2, 3)},
             "measured_pitch": 0.0, "measured_roll": 0.0} for i in range(101)]
    summaries = {"energy_optimal": report.phase_summary(rows)}
    report.add_energy_budgets(summaries, {"energy_optimal": rows}, params)
    b = summaries["energy_optimal"]["energy_budget"]
    assert b["rigid_work_positive_J"] == pytest.approx(1.0, rel=1e-6)
    assert b["actuator_work_positive_J"] == 0.0 and b["spring_energy_stored_J"] == pytest.approx(0.0, abs=1e-12)
    table = report.summary_table(summaries, 0.05, 63.0)
    assert "energy budget over the stance" in table and "1185 W" in table
