"""Truth files of the simulated rig (vsm_sim.truth): the loader (the model's own rig.yaml reader plus
`imperfections`), its refusals, the committed moderate example, the random generator within its
ranges (seeded, printed) and the commands that take them (`vsm_sim truth`, `vsm_sim rig --truth`)."""
from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from vsm_control.config import ConfigError, config_path, load_yaml
from vsm_control.model.params import load_params
from vsm_sim.truth import (Imperfections, TruthRanges, leg_springs, load_truth, load_truth_ranges, random_truth,
                           truth_from_dict,
                           write_truth)

MODERATE = Path(__file__).resolve().parents[1] / "config" / "truth_moderate.yaml"
MM = 1e-3


@pytest.fixture(scope="module")
def rig_yaml() -> dict:
    return load_yaml(config_path("rig.yaml"))


def test_rig_yaml_is_a_truth_of_the_ideal_rig(rig_yaml):
    """Without `imperfections` a truth is the rig.yaml it is: the same parameters to the bit, ideal."""
    truth = truth_from_dict(rig_yaml)
    ideal = load_params()
    for name in ("base_points", "platform_points", "u"):
        assert np.array_equal(getattr(truth.params, name), getattr(ideal, name))
    assert truth.params.spring.to_dict() == ideal.spring.to_dict()
    assert truth.imperfections == Imperfections() and truth.imperfections.ideal


def test_the_moderate_truth_has_the_documented_errors(rig_yaml):
    """truth_moderate.yaml against rig.yaml: each VSM attachment point moved 1 mm (1e-9 m), chamber a
    p0 +3 %, chamber b -2 %, V0 = 1.1 A d0 (10 % dead volume), load unit unchanged; imperfections
    10 N friction, 3 N offsets, 1 % gains, 5 mrad angle offsets, 3 mm encoder offsets."""
    truth = load_truth(MODERATE)
    ideal = load_params()
    p = truth.params
    for name in ("base_points", "platform_points"):
        moved = np.linalg.norm(getattr(p, name) - getattr(ideal, name), axis=1)
        assert np.allclose(moved, MM, rtol=0, atol=1e-9), (name, moved)
    assert np.array_equal(p.u, ideal.u)
    assert p.spring.p0_a / ideal.spring.p0_a == pytest.approx(1.03, abs=1e-12)
    assert p.spring.p0_b / ideal.spring.p0_b == pytest.approx(0.98, abs=1e-12)
    for v0 in (p.spring.V0_a, p.spring.V0_b):
        assert v0 / (p.spring.area * p.spring.d0) == pytest.approx(1.10, abs=1e-12)
    assert np.array_equal(p.load_unit.base_points, ideal.load_unit.base_points)
    imp = truth.imperfections
    assert imp.seal_friction == (10.0, 10.0, 10.0)
    assert np.allclose(np.abs(imp.force_offset), 3.0) and np.allclose(np.abs(np.subtract(imp.force_gain, 1)), 0.01)
    assert np.allclose(np.abs(imp.angle_offset), 0.005) and np.allclose(np.abs(imp.encoder_offset), 3 * MM)
    assert truth.source == MODERATE.resolve()


@pytest.mark.parametrize("imperfections,field", [
    ({"seal_frictions": [1, 2, 3]}, "unknown keys"),
    ({"seal_friction": [1.0, 2.0]}, "imperfections.seal_friction"),
    ({"seal_friction": [1.0, -2.0, 0.0]}, "imperfections.seal_friction"),
    ({"force_gain": [1.0, 1.0, 0.0, 1.0, 1.0]}, "imperfections.force_gain"),
    ({"force_offset": [0.0, float("nan"), 0.0, 0.0, 0.0]}, "imperfections.force_offset"),
    ({"angle_offset": [0.0, 0.0, 0.0]}, "imperfections.angle_offset"),
    ({"encoder_offset": "3 mm"}, "imperfections.encoder_offset"),
    ([1, 2], "imperfections: must be a mapping"),
])
def test_bad_imperfections_are_refused_with_the_field(rig_yaml, imperfections, field):
    with pytest.raises(ConfigError, match=field):
        truth_from_dict({**rig_yaml, "imperfections": imperfections})


def test_partial_imperfections_default_to_ideal(rig_yaml):
    imp = truth_from_dict({**rig_yaml, "imperfections": {"angle_offset": [0.01, -0.02]}}).imperfections
    assert imp.angle_offset == (0.01, -0.02)
    assert imp.seal_friction == (0.0,) * 3 and imp.force_gain == (1.0,) * 5 and imp.encoder_offset == (0.0,) * 5
    assert not imp.transducers_ideal and not imp.ideal


def test_bad_rig_part_is_refused_by_the_model_loader_naming_file_and_field(rig_yaml, tmp_path):
    data = copy.deepcopy(rig_yaml)
    data["spring"]["chamber_a"]["V0"] = 0.5 * data["spring"]["area"] * data["spring"]["d0"]   # shorter than d0
    path = write_truth(data, tmp_path / "bad.yaml")
    with pytest.raises(ConfigError, match=r"bad\.yaml: spring\.chamber_a\.V0"):
        load_truth(path)


def test_per_leg_spring_entries_are_never_silently_ignored(rig_yaml):
    """`spring.legs` of a truth file reaches the simulated rig: each leg its own p0."""
    data = copy.deepcopy(rig_yaml)
    legs = [{"chamber_a": {"p0": 1.0e5 + 2.0e3 * i}, "chamber_b": {"p0": 1.0e5}} for i in range(3)]
    data["spring"]["legs"] = legs
    springs = truth_from_dict(data).params.springs
    assert [s.p0_a for s in springs] == [1.0e5, 1.02e5, 1.04e5]
    assert [s.p0_a for s in leg_springs(truth_from_dict(data).params)] == [1.0e5, 1.02e5, 1.04e5]


def _assert_within(truth_data: dict, base: dict, ranges: TruthRanges) -> None:
    base_p = truth_from_dict(base).params
    p = truth_from_dict(truth_data).params
    imp = truth_from_dict(truth_data).imperfections
    for name in ("base_points", "platform_points"):
        assert np.all(np.linalg.norm(getattr(p, name) - getattr(base_p, name), axis=1) <= ranges.attachment_points)
    assert np.linalg.norm(p.u - base_p.u) <= ranges.u
    for side in ("a", "b"):
        assert abs(getattr(p.spring, f"p0_{side}") / getattr(base_p.spring, f"p0_{side}") - 1.0) <= ranges.p0
        dead = getattr(p.spring, f"V0_{side}") / (p.spring.area * p.spring.d0) - 1.0
        assert -1e-12 <= dead <= ranges.V0
    assert all(0.0 <= f <= ranges.seal_friction for f in imp.seal_friction)
    assert all(abs(o) <= ranges.force_offset for o in imp.force_offset)
    assert all(abs(g - 1.0) <= ranges.force_gain for g in imp.force_gain)
    assert all(abs(o) <= ranges.angle_offset for o in imp.angle_offset)
    assert all(abs(e) <= ranges.encoder_offset for e in imp.encoder_offset)
    assert np.array_equal(p.load_unit.platform_points, base_p.load_unit.platform_points)


def test_random_truths_stay_within_the_issue_ranges_and_use_them(rig_yaml, capsys):
    """20 seeds: every drawn error within config/truth_ranges.yaml (issue #11's ranges), and over the
    seeds the errors reach beyond half of each range (the ranges are used, not just respected)."""
    ranges = load_truth_ranges()
    assert ranges == TruthRanges(attachment_points=0.002, u=0.002, p0=0.05, V0=0.15, seal_friction=20.0,
                                 force_offset=5.0, force_gain=0.02, angle_offset=0.01, encoder_offset=0.005)
    friction, encoder = [], []
    for seed in range(20):
        data = random_truth(seed, ranges)
        _assert_within(data, rig_yaml, ranges)
        friction += data["imperfections"]["seal_friction"]
        encoder += data["imperfections"]["encoder_offset"]
    assert max(friction) > 0.5 * ranges.seal_friction and max(np.abs(encoder)) > 0.5 * ranges.encoder_offset
    printed = capsys.readouterr().out
    assert all(f"seed {seed}\n" in printed for seed in range(20))


def test_random_truth_is_reproducible_from_its_seed_and_written_loadable(tmp_path, capsys):
    a = random_truth(1234, path=tmp_path / "a.yaml")
    b = random_truth(1234)
    c = random_truth(1235)
    assert a == b and a != c
    text = (tmp_path / "a.yaml").read_text()
    assert text.startswith("# Random truth of the simulated rig, seed 1234")
    assert yaml.safe_load(text) == a
    assert load_truth(tmp_path / "a.yaml").imperfections == truth_from_dict(a).imperfections
    drawn = random_truth(None)                        # no seed: one is drawn and printed
    seed = int(capsys.readouterr().out.strip().splitlines()[-1].rsplit(" ", 1)[1])
    assert random_truth(seed) == drawn


def test_truth_ranges_need_every_key_non_negative():
    good = load_truth_ranges().__dict__
    with pytest.raises(ConfigError, match="exactly the keys"):
        TruthRanges.from_mapping({k: v for k, v in good.items() if k != "u"})
    with pytest.raises(ConfigError, match="truth_ranges.p0"):
        TruthRanges.from_mapping({**good, "p0": -0.1})


def _run(*args, timeout=60.0):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=timeout)


def test_truth_command_writes_a_truth_and_prints_its_seed(tmp_path):
    out = tmp_path / "t.yaml"
    done = _run("vsm_sim.truth", "--seed", "77", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "seed 77" in done.stdout
    assert load_yaml(out) == random_truth(77)
    bad = _run("vsm_sim.truth", "--seed", "1", "--out", str(tmp_path / "x.yaml"), "--ranges", str(MODERATE))
    assert bad.returncode == 2 and "exactly the keys" in bad.stderr


def test_rig_command_refuses_a_bad_truth_before_touching_the_bus(tmp_path, rig_yaml):
    """Exit code 2 and the reason on stderr: an invalid truth, and seal friction on the quasi-static rig."""
    bad = write_truth({**rig_yaml, "imperfections": {"force_gain": [1, 1, 1, 1]}}, tmp_path / "bad.yaml")
    done = _run("vsm_sim.rig", "--interface", "virtual", "--channel", "unused", "--truth", str(bad))
    assert done.returncode == 2 and "imperfections.force_gain" in done.stderr, done.stderr
    done = _run("vsm_sim.rig", "--interface", "virtual", "--channel", "unused", "--truth", str(MODERATE))
    assert done.returncode == 2 and "dynamic" in done.stderr, done.stderr
    done = _run("vsm_sim.rig", "--truth", str(tmp_path / "missing.yaml"))
    assert done.returncode == 2 and "missing.yaml" in done.stderr, done.stderr


@pytest.mark.parametrize("truth", [None, MODERATE], ids=["ideal", "moderate"])
def test_rig_command_runs_the_truth_it_is_given(truth):
    """`vsm_sim rig --model dynamic [--truth PATH]` boots and names its truth in the ready line."""
    args = [sys.executable, "-m", "vsm_sim.rig", "--model", "dynamic", "--interface", "virtual", "--channel",
            "vsm-truth-cmd"] + ([] if truth is None else ["--truth", str(truth)])
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("vsm_sim rig ready"), line + proc.stderr.read()
        assert line.rstrip().endswith(f"truth {truth.resolve() if truth else 'ideal'})"), line
    finally:
        proc.terminate()
        assert proc.wait(timeout=20) == 0
