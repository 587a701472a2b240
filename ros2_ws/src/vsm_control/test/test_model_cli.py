"""vsm-model command line: JSON keys and values, exit codes, analysis and gait outputs."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vsm_control.model import cli
from vsm_control.model import kinematics as K
from vsm_control.model import params as P

REQUIRED = {"status", "pose", "external_torque", "actuator_lengths", "spring_deflections", "leg_forces",
            "stiffness_matrix", "stiffness_eigenvalues", "params", "residuals", "iterations"}


def _run(capsys, argv):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_inverse_json_is_self_contained(capsys):
    code, out, _ = _run(capsys, ["inverse", "--pitch", "0.1", "--roll", "0", "--torque", "20", "0",
                                 "--pitch-stiffness", "400", "--json"])
    assert code == 0
    d = json.loads(out)
    assert REQUIRED <= set(d)
    assert d["status"] == "ok" and d["pose"] == [0.1, 0.0] and d["external_torque"] == [20.0, 0.0]
    assert set(d["params"]) >= {"base_points", "platform_points", "u", "convention", "spring"}
    assert set(d["params"]["spring"]) >= {"kappa", "area", "p0", "d0"}
    assert np.array(d["stiffness_matrix"]).shape == (2, 2) and len(d["stiffness_eigenvalues"]) == 2
    assert d["reachable_range"]["pitch_stiffness"][0] <= 400.0 <= d["reachable_range"]["pitch_stiffness"][1]
    # recheck from the JSON alone (no model code): eq. 3.2-3.4 and 3.17 and f = J†ᵀτ
    pr = d["params"]
    s, b, u = np.array(pr["base_points"]), np.array(pr["platform_points"]), np.array(pr["u"])
    beta, gamma = d["pose"]
    cb, sb, cg, sg = np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    rot = np.array([[1, 0, 0], [0, cg, -sg], [0, sg, cg]]) @ np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    lengths = np.linalg.norm(u + b @ rot.T - s, axis=1)
    assert np.allclose(np.array(d["actuator_lengths"]) + np.array(d["spring_deflections"]), lengths, atol=1e-12)
    sp = pr["spring"]
    qf = np.array(d["spring_deflections"])
    c0 = sp["p0"] * sp["area"] * sp["d0"] ** sp["kappa"]
    tau = c0 * ((sp["d0"] + qf) ** -sp["kappa"] - (sp["d0"] - qf) ** -sp["kappa"])
    assert np.allclose(tau, d["leg_forces"], atol=1e-8)
    h = 1e-6
    jac = []
    for e in np.eye(2):
        lp = K.leg_lengths(P.load_params(), np.array(d["pose"]) + h * e)
        lm = K.leg_lengths(P.load_params(), np.array(d["pose"]) - h * e)
        jac.append((lp - lm) / (2 * h))
    assert np.allclose(np.array(jac) @ tau, d["external_torque"], atol=1e-6)
    assert d["stiffness_matrix"][0][0] == pytest.approx(400.0, rel=1e-6)


def test_inverse_weighted_fit_and_forward_round_trip(capsys):
    code, out, _ = _run(capsys, ["inverse", "--pitch", "5", "--roll", "-2", "--deg", "--torque", "3", "1",
                                 "--stiffness", "500", "450", "--json"])
    assert code == 0
    inv = json.loads(out)
    assert inv["objective"] == "weighted_fit"
    qa = [str(v) for v in inv["actuator_lengths"]]
    code, out, _ = _run(capsys, ["forward", "--actuators", *qa, "--torque", "3", "1", "--json"])
    assert code == 0
    fw = json.loads(out)
    assert REQUIRED <= set(fw)
    assert np.allclose(fw["pose"], inv["pose"], atol=1e-10)
    assert np.allclose(fw["spring_deflections"], inv["spring_deflections"], atol=1e-11)
    code, out, _ = _run(capsys, ["stiffness", "--actuators", *qa, "--torque", "3", "1", "--json"])
    st = json.loads(out)
    assert code == 0 and np.allclose(st["stiffness_matrix"], inv["stiffness_matrix"], rtol=1e-8)
    code, out, _ = _run(capsys, ["stiffness", "--actuators", *qa, "--pitch", str(inv["pose"][0]), "--roll",
                                 str(inv["pose"][1]), "--json"])
    st2 = json.loads(out)
    assert code == 0 and np.allclose(st2["external_torque"], [3.0, 1.0], atol=1e-9)


def test_failures_and_bad_input_exit_codes(capsys):
    code, out, _ = _run(capsys, ["inverse", "--pitch", "0.1", "--roll", "0", "--torque", "0", "0",
                                 "--pitch-stiffness", "5", "--json"])
    d = json.loads(out)
    assert code == 1 and d["status"] == "stiffness_target_unreachable" and d["reachable_range"]["pitch_stiffness"]
    code, out, _ = _run(capsys, ["inverse", "--pitch", "1.2", "--roll", "0", "--json"])
    d = json.loads(out)
    assert code == 1 and d["status"] == "pose_outside_workspace" and d["actuator_lengths"] == [None] * 3
    code, out, err = _run(capsys, ["inverse", "--pitch", "nan", "--roll", "0"])
    assert code == 2 and "finite" in err
    code, out, err = _run(capsys, ["forward", "--actuators", "0.3", "0.3", "0.3", "--config", "/nonexistent.yaml"])
    assert code == 2
    code, out, _ = _run(capsys, ["inverse", "--pitch", "0.1", "--roll", "0", "--torque", "113.4", "0", "--json"])
    d = json.loads(out)
    assert code == 1 and d["status"] == "infeasible_limits"
    code, out, _ = _run(capsys, ["inverse", "--pitch", "0.1", "--roll", "0", "--torque", "113.4", "0", "--offline",
                                 "--json"])
    assert code == 0 and max(abs(v) for v in json.loads(out)["leg_forces"]) > 500.0


def test_analysis_writes_plots_and_csv(tmp_path, capsys):
    code, out, err = _run(capsys, ["analysis", "--out", str(tmp_path), "--n-pitch", "9", "--n-roll", "5", "--json"])
    assert code == 0
    d = json.loads(out)
    for name in d["files"]:
        assert (tmp_path / name).stat().st_size > 100
    assert {"manipulability_dexterity.png", "actuator_table4.csv", "manipulability.csv"} <= set(d["files"])
    assert d["redundant_never_below_non_redundant"] is True
    assert d["non_redundant_singular_in_work_range"] is False
    t4 = d["table4"]
    # Table 4 form: pitch 1.8 Nm/kg * 63 kg at 15 rad/s, roll 0.25 Nm/kg at 2.5 rad/s
    assert t4["pitch"]["max_velocity_m_s"] == pytest.approx(15.0 * 0.06, rel=1e-9)
    assert t4["pitch"]["max_force_N"] > 2000.0 and t4["roll"]["max_force_N"] < 500.0
    assert "[" in err and "%" in err  # progress bar on stderr
    rows = (tmp_path / "manipulability.csv").read_text().splitlines()
    assert len(rows) == 1 + 9 * 5


def test_gait_writes_plots_and_csv(tmp_path, capsys):
    code, out, _ = _run(capsys, ["gait", "--out", str(tmp_path), "--points", "6", "--no-rig", "--json", "--quiet"])
    assert code == 0
    d = json.loads(out)
    assert "gait_offline_energy_optimal.csv" in d["files"] and "gait_offline.png" in d["files"]
    for name in d["files"]:
        assert (tmp_path / name).stat().st_size > 100
    run = d["runs"]["offline.energy_optimal"]
    assert run["solved"] == 6 and run["max_back_pose_error_rad"] < 1e-10


def test_python_dash_m_entry_point():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(Path(cli.__file__).resolve().parents[2]) + os.pathsep + env.get("PYTHONPATH", "")
    res = subprocess.run([sys.executable, "-m", "vsm_control.model.cli", "inverse", "--pitch", "0", "--roll", "0",
                          "--json"], capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["status"] == "ok"
