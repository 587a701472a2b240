"""Per-leg springs (rig.yaml spring.legs), the calibration section and the rig.yaml round trip
(issue #11 needs an imperfect rig: each leg's spring with its own filling pressures and dead volume)."""
import copy
import math

import numpy as np
import pytest
import yaml

from model_cases import rig
from vsm_control.model import kinematics as Kin
from vsm_control.model import params as P
from vsm_control.model import quasistatic as Q
from vsm_control.model import spring as S
from vsm_control.model import stiffness as St
from vsm_control.model.calibration import SensorCalibration

LEGS = [{"chamber_a": {"p0": 1.35e5}, "chamber_b": {"p0": 0.95e5, "V0": 1.25e-5}},
        {"chamber_a": {"V0": 1.3e-5}},
        {"chamber_a": {"p0": 1.1e5, "V0": 1.15e-5}, "chamber_b": {"p0": 1.2e5}}]
CALIBRATION = {"force_offset": [1.5, -2.0, 0.5, 3.0, -1.0], "force_gain": [1.01, 0.98, 1.002, 0.995, 1.03],
               "angle_offset": [0.004, -0.002], "seal_friction": [6.0, 4.5, 5.2],
               "std": {"force": [0.4, 0.4, 0.5, 0.3, 0.3]}, "source": "test", "date": "2026-06-11"}
REQUESTS = [((0.0, 0.0), (0.0, 0.0)), ((0.15, -0.05), (6.0, -2.0)), ((-0.3, 0.1), (-12.0, 4.0))]


@pytest.fixture(scope="module")
def three():
    return rig().derive({"spring": {"legs": LEGS}})


def test_three_springs_parse_and_common_spring_guard(three):
    sp = three.springs
    assert len({id(s) for s in sp}) == 3 and sp[0].p0_a == 1.35e5 and sp[1].V0_a == 1.3e-5
    assert sp[1].p0_a == rig().spring.p0_a  # keys a leg does not give keep the common values
    with pytest.raises(P.ParameterError, match="params.springs"):
        _ = three.spring
    # per-leg stroke limits: the fraction of each leg's d0 (equal d0 here), pressure check per leg
    assert three.limits.spring_strokes == pytest.approx([0.95 * s.d0 for s in sp])
    short = rig().derive({"spring": {"legs": [{}, {}, {"d0": 0.012}]}})
    assert short.limits.spring_strokes[2] == pytest.approx(0.95 * 0.012)
    assert short.limits.max_spring_stroke == pytest.approx(0.95 * 0.012)
    assert short.springs[2].V0_a == pytest.approx(rig().spring.V0_a - rig().spring.area * (0.015 - 0.012))


@pytest.mark.parametrize("legs, field", [
    ([{}, {}], "spring.legs"),
    ([{}, {}, {"kappa": 1.3}], "spring.legs[2].kappa"),
    ([{}, {"chamber_a": {"p0": -1.0}}, {}], "spring.legs[1].chamber_a.p0"),
    ([{"chamber_b": {"V0": 1e-7}}, {}, {}], "spring.legs[0].chamber_b.V0"),
    ([{}, "soft", {}], "spring.legs[1]"),
])
def test_bad_leg_overrides_name_the_field(legs, field):
    with pytest.raises(P.ParameterError) as exc:
        rig().derive({"spring": {"legs": legs}})
    assert str(exc.value).startswith(field), str(exc.value)


def test_equal_overrides_are_bit_identical_to_the_common_spring():
    p = rig()
    same = p.derive({"spring": {"legs": [{"chamber_a": {"p0": p.spring.p0_a}}, {}, {"d0": p.spring.d0}]}})
    assert same.spring is same.springs[1]  # one spring object, one law
    for pose, f in REQUESTS:
        for obj, kw in (("weighted_fit", {"pitch_stiffness": 400.0, "roll_stiffness": 500.0}), ("min_energy", {}),
                        ("pitch_stiffness", {"pitch_stiffness": 450.0})):
            a = Q.solve_inverse(p, pose, f, obj, **kw)
            b = Q.solve_inverse(same, pose, f, obj, **kw)
            assert a.preload == b.preload and np.array_equal(a.actuator_lengths, b.actuator_lengths)
            assert np.array_equal(a.stiffness_matrix, b.stiffness_matrix)
        fa = Q.solve_forward(p, a.actuator_lengths, f)
        fb = Q.solve_forward(same, a.actuator_lengths, f)
        assert np.array_equal(fa.pose, fb.pose) and np.array_equal(fa.leg_forces, fb.leg_forces)


def _torque(p, pose, q_a):
    lengths, jac, _ = Kin.leg_geometry(p, pose)
    tau = [S.spring_force(sp, length - q) for sp, length, q in zip(p.springs, lengths, q_a)]
    return jac.T @ np.array(tau)


def test_per_leg_inverse_forward_equilibrium_and_k_against_finite_differences(three):
    p = three
    h = 1e-6
    for pose, f in REQUESTS:
        for obj, kw in (("weighted_fit", {"pitch_stiffness": 400.0, "roll_stiffness": 500.0}), ("min_energy", {}),
                        ("preload", {"preload": 80.0})):
            res = Q.solve_inverse(p, pose, f, obj, **kw)
            assert res.success, res.reason
            lengths, jac, _ = Kin.leg_geometry(p, pose)
            tau = np.array([S.spring_force(sp, q) for sp, q in zip(p.springs, res.spring_deflections)])
            assert np.allclose(res.leg_forces, tau, atol=1e-8)               # each leg's own law [N]
            assert np.linalg.norm(jac.T @ tau - np.array(f)) < 1e-9          # equilibrium [Nm]
            assert np.allclose(res.actuator_lengths + res.spring_deflections, lengths, atol=1e-12)
            pa = [S.chamber_pressures(sp, q) for sp, q in zip(p.springs, res.spring_deflections)]
            assert np.allclose(res.chamber_pressures, pa, rtol=1e-12)
            energy = sum(S.spring_energy(sp, q) for sp, q in zip(p.springs, res.spring_deflections))
            assert res.spring_energy == pytest.approx(energy, rel=1e-9, abs=1e-12)
            # K = -df/dx at fixed q_a (central differences, each leg's law) [Nm/rad]
            x = np.array(pose)
            fd = -np.stack([(_torque(p, x + h * e, res.actuator_lengths) - _torque(p, x - h * e, res.actuator_lengths))
                            / (2 * h) for e in np.eye(2)], axis=1)
            k = St.stiffness_matrix(p, pose, res.actuator_lengths)
            assert np.max(np.abs(k - fd)) < 1e-6 * np.max(np.abs(k))
            assert np.allclose(res.stiffness_matrix, k, rtol=1e-9, atol=1e-9)
            # the forward problem (Alg. 2) finds the same equilibrium from q_a and f
            fw = Q.solve_forward(p, res.actuator_lengths, f)
            assert fw.success and fw.residual < 1e-9
            assert np.allclose(fw.pose, pose, atol=1e-10)
            assert np.allclose(fw.spring_deflections, res.spring_deflections, atol=1e-11)
            full = Q.solve_forward_full(p, res.actuator_lengths, res.spring_deflections)
            assert np.allclose(full.external_torque, f, atol=1e-9)
    # the three legs really differ: at neutral without load the preload-free state is not zero force
    res = Q.solve_inverse(p, (0.0, 0.0), (0.0, 0.0), "preload", preload=0.0)
    assert np.ptp(res.spring_deflections) > 1e-4


def test_stiffness_from_leg_forces_per_leg(three):
    res = Q.solve_inverse(three, (0.1, 0.05), (5.0, 1.0), "preload", preload=60.0)
    st = St.stiffness_from_leg_forces(three, res.pose, res.leg_forces)
    assert np.allclose(st.actuator_lengths, res.actuator_lengths, atol=1e-12)
    assert np.allclose(st.matrix, res.stiffness_matrix, rtol=1e-9)


def test_round_trip_load_dump_load(tmp_path, three):
    p = three.derive({"calibration": CALIBRATION, "imperfections": {"seal_friction": [9.0, 9.0, 9.0]}})
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(P.params_to_dict(p)))
    q = P.load_params(path)
    assert q.springs == p.springs and q.calibration == p.calibration
    assert q.calibration.metadata == {k: v for k, v in CALIBRATION.items() if k not in
                                      ("force_offset", "force_gain", "angle_offset", "seal_friction")}
    for name in ("base_points", "platform_points", "u"):
        assert np.array_equal(getattr(q, name), getattr(p, name))
    assert q.limits.to_dict() == p.limits.to_dict() and q.load_unit.to_dict() == p.load_unit.to_dict()
    assert P.params_to_dict(q) == P.params_to_dict(p)
    assert "imperfections" not in P.params_to_dict(p)  # the truth is never written back
    # the default rig round-trips too, with the same spring object in every leg
    d = P.load_params()
    path.write_text(yaml.safe_dump(P.params_to_dict(d)))
    back = P.load_params(path)
    assert back.has_common_spring and back.spring == d.spring and back.calibration.is_ideal
    assert "legs" not in P.params_to_dict(d)["spring"] and "calibration" not in P.params_to_dict(d)


def test_imperfections_section_is_accepted_and_ignored():
    base = rig()
    data = copy.deepcopy(base.raw)
    data["imperfections"] = {"seal_friction": [5.0, 5.0, 5.0], "force_offset": [1.0] * 5, "force_gain": [1.0] * 5,
                             "angle_offset": [0.01, 0.0], "encoder_offset": [1e-4, 0.0, -1e-4]}
    p = P.params_from_dict(data)
    assert p.calibration.is_ideal and p.springs == base.springs
    r1 = Q.solve_inverse(p, (0.1, 0.0), (2.0, 0.0))
    r0 = Q.solve_inverse(base, (0.1, 0.0), (2.0, 0.0))
    assert np.array_equal(r1.actuator_lengths, r0.actuator_lengths)


def test_sensor_calibration_is_the_exact_inverse_of_the_sensor_law():
    cal = P.params_from_dict({**rig().raw, "calibration": CALIBRATION}).calibration
    rng = np.random.default_rng(5)
    print("seed", 5)
    true_f = rng.uniform(-500, 500, (7, 5))
    raw = cal.sensor_forces(true_f)
    assert np.allclose(raw, np.array(CALIBRATION["force_gain"]) * true_f + np.array(CALIBRATION["force_offset"]),
                       rtol=0, atol=1e-12)
    assert np.allclose(cal.correct_forces(raw), true_f, rtol=0, atol=1e-10)
    true_x = rng.uniform(-0.3, 0.3, (4, 2))
    assert np.allclose(cal.correct_pose(cal.sensor_pose(true_x)), true_x, rtol=0, atol=1e-15)
    assert np.allclose(cal.correct_pose([0.104, -0.002]), [0.1, 0.0], atol=1e-15)  # one reading, shape (2,)
    ideal = SensorCalibration()
    assert ideal.is_ideal and np.array_equal(ideal.correct_forces(true_f[0]), true_f[0])
    with pytest.raises(ValueError):
        cal.correct_forces([1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        cal.correct_pose([math.nan, 0.0])


@pytest.mark.parametrize("key, value, field", [
    ("force_gain", [1.0, 1.0, 0.0, 1.0, 1.0], "calibration.force_gain"),
    ("force_offset", [0.0, 0.0, 0.0], "calibration.force_offset"),
    ("angle_offset", [0.0, float("nan")], "calibration.angle_offset"),
    ("seal_friction", [1.0, -2.0, 0.0], "calibration.seal_friction"),
])
def test_bad_calibration_names_the_field(key, value, field):
    with pytest.raises(P.ParameterError) as exc:
        P.params_from_dict({**rig().raw, "calibration": {**CALIBRATION, key: value}})
    assert str(exc.value).startswith(field), str(exc.value)


def test_with_spring_stroke_keeps_per_leg_pressures(three):
    p15 = three.with_spring_stroke(0.02)
    assert all(sp.d0 == 0.02 and sp.V0_a == pytest.approx(sp.area * 0.02) for sp in p15.springs)
    assert [sp.p0_a for sp in p15.springs] == [sp.p0_a for sp in three.springs]
