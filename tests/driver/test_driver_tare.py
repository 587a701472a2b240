"""Tare and zeroing in the driver's TARE state (vsm_control.driver.tare, driver.commissioning) on the
truth rig with its sensor noise, the workshop fixtures set on the simulated rig (vented springs,
detached control unit, pinned ankle): the offsets of the truth within their statistical uncertainty,
raw readings whatever the rig file's calibration, nothing moved, and the state left only when the
full check passes again. In-process (the simulator's true state at hand). Units: N, rad, m."""
from __future__ import annotations

import math

import numpy as np
import pytest

from vsm_control.canbus import cia402
from vsm_control.driver.safety import CommandRejected
from vsm_control.driver.states import DriverFault
from vsm_control.driver.tare import TareRefused, requested_samples, tare_statistics
from vsm_sim.sensors import RigSensors

from support.driver_harness import rig_and_driver

DYNAMIC = {"cycle_period": 0.004}
SAMPLES = 400
FORCE_COUNT, ANGLE_COUNT = 0.1, 1e-4       # [N], [rad] the measuring module's resolution (can_bus.yaml)


def _preload(h, dq: float = -0.004) -> None:
    """Move the VSM spindles by dq [m] (the braked control unit holds the ankle): springs loaded."""
    q = h.measured().actuator_positions + dq
    h.command_toward(q, lambda: np.max(np.abs(h.measured().actuator_positions - q)) < 3e-6, "preload")
    h.wait_cycles(50)


def test_tare_with_fixtures_gives_the_truths_offsets(truth, calibrated):
    """On the rig file calibrated from the truth (support.truth_calibration): Tare answers the raw
    offsets, while the corrected measurement (what RigState carries) reads zero in the tare state."""
    with rig_and_driver(truth=truth, limits=calibrated, sensors=RigSensors.from_file(), **DYNAMIC) as h:
        _preload(h)
        h.cycle.enter_tare()
        assert h.cycle.state == "TARE"
        assert h.sim_states() == [cia402.SWITCH_ON_DISABLED] * 5
        with pytest.raises(CommandRejected, match="not enabled"):
            h.cycle.command_actuators(h.measured().actuator_positions)
        q_before = h.model.actuator_positions.copy()
        h.rig.set_fixture(vent_springs=True, detach_load_unit=True, pin_ankle=True)
        h.wait_cycles(25)
        assert h.cycle.state == "TARE"                      # the vented springs do not fault the driver
        assert np.allclose(h.model.leg_forces, 0.0, atol=1e-9) and np.allclose(h.model.pose, 0.0)
        rows = h.cycle.tare_samples(SAMPLES)
        result = tare_statistics(rows, True, True, h.limits)
        assert result.samples == SAMPLES
        imp = truth.imperfections
        f_err = np.array(result.force_offsets) - np.array(imp.force_offset)
        a_err = np.array(result.angle_offsets) - np.array(imp.angle_offset)
        f_tol = 4.0 * np.array(result.force_std) / math.sqrt(SAMPLES) + FORCE_COUNT / 2
        a_tol = 4.0 * np.array(result.angle_std) / math.sqrt(SAMPLES) + ANGLE_COUNT / 2
        print(f"tare, {SAMPLES} samples: force offset errors {np.round(f_err, 4).tolist()} N "
              f"(tolerance {np.round(f_tol, 4).tolist()}), angle offset errors {np.round(a_err, 7).tolist()} rad "
              f"(tolerance {np.round(a_tol, 7).tolist()}); std {np.round(result.force_std, 3).tolist()} N, "
              f"{np.round(result.angle_std, 6).tolist()} rad")
        assert np.all(np.abs(f_err) <= f_tol) and np.all(np.abs(a_err) <= a_tol)
        assert np.all(np.array(result.force_std) > 0.3) and np.all(np.array(result.force_std) < 1.0)   # 0.5 N noise
        assert np.max(np.abs(h.model.actuator_positions - q_before)) <= 1e-6                         # nothing moved
        corrected = h.measured()                          # calibrated: zero force, zero pose (to the noise)
        assert np.max(np.abs(corrected.leg_forces)) < 3.0 and np.max(np.abs(corrected.pose)) < 1e-3
        # the springs still vented: the spring model (80 N preload) disagrees, the state is not left
        with pytest.raises(DriverFault, match="cannot leave the tare state: leg . sensors implausible"):
            h.cycle.leave_tare()
        h.rig.set_fixture(vent_springs=False, detach_load_unit=False, pin_ankle=False)
        h.cycle.leave_tare()
        h.cycle.enable()
        h.wait_cycles(50)
        assert h.cycle.state == "RUNNING"


def test_tare_requests_outside_the_tare_state_or_beyond_bounds_are_refused():
    with rig_and_driver() as h:
        with pytest.raises(DriverFault, match="tare needs the tare state"):
            h.cycle.tare_samples(10)
        for bad in (1, h.limits.tare_max_samples + 1):
            with pytest.raises(TareRefused, match="samples"):
                requested_samples(bad, h.limits)
        assert requested_samples(0, h.limits) == h.limits.tare_samples
        h.cycle.enter_tare()
        rows = h.cycle.tare_samples(20)
        noisy = [list(r) for r in rows]
        for k, r in enumerate(noisy):
            r[1] += 20.0 * (-1) ** k                    # a force channel swinging by 20 N: not at rest
        with pytest.raises(TareRefused, match="force channel 2 std"):
            tare_statistics(noisy, True, False, h.limits)
        only_angles = tare_statistics(noisy, False, True, h.limits)
        assert all(math.isnan(v) for v in only_angles.force_offsets) and only_angles.samples == 20
        h.cycle.leave_tare()
        h.cycle.enable()
        assert h.cycle.state == "RUNNING"
