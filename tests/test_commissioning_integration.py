"""Commissioning across processes, as `./vsm calibrate` and an operator use it: the rig process with a
truth of its own (vsm_sim truth_moderate.yaml, dynamic model, sensor noise), the driver on a rig file
calibrated from that truth (support.truth_calibration), real DDS between them.

  * activate homes the truth's incremental drives: RigState.homed all true, the rig enabled;
  * vsm/tare_state (std_srvs/SetBool) puts the driver into its tare state, vsm_sim/set_fixture sets
    the workshop fixtures, vsm/tare answers the truth's raw offsets within their uncertainty
    (4 std/sqrt(N) plus half the measuring module's count), the tare state is left again;
  * vsm/home re-homes every drive and the rig runs again.
Units: N, rad, s.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from std_srvs.srv import SetBool, Trigger

from support.rig_system import rig_system
from support.truth_calibration import write_calibrated_rig_file
from vsm_control import topics
from vsm_control.config import config_path
from vsm_interfaces.msg import RigState
from vsm_interfaces.srv import SetFixture, Tare
from vsm_sim.rig_ros import SET_FIXTURE_SERVICE
from vsm_sim.sim_config import SIM_PACKAGE
from vsm_sim.truth import load_truth

pytestmark = pytest.mark.integration

TRUTH = config_path("truth_moderate.yaml", SIM_PACKAGE)
SAMPLES = 300
FORCE_COUNT, ANGLE_COUNT = 0.1, 1e-4       # [N], [rad] the measuring module's resolution
STATE_TIMEOUT = 20.0                      # [s]


@pytest.fixture(scope="module")
def commissioning(tmp_path_factory):
    log_dir = tmp_path_factory.mktemp("commissioning")
    rig_file = write_calibrated_rig_file(load_truth(TRUTH), log_dir / "calibrated_rig.yaml")
    with rig_system(log_dir, start=lambda s: (s.start_rig(), s.start_driver()), truth=TRUTH,
                    rig_params=rig_file) as system:
        system.tare_state_client = system.create_client(SetBool, topics.TARE_STATE)
        system.tare_client = system.create_client(Tare, topics.TARE)
        system.home_client = system.create_client(Trigger, topics.HOME)
        system.fixture_client = system.create_client(SetFixture, SET_FIXTURE_SERVICE)
        yield system


def _fixtures(system, on: bool):
    answer = system.call(system.fixture_client, SetFixture.Request(vent_springs=on, detach_load_unit=on, pin_ankle=on))
    assert answer.success, answer.message
    return answer


def test_activate_homes_and_the_tare_state_gives_the_truths_offsets(commissioning):
    rig = commissioning
    truth = load_truth(TRUTH)
    rig.wait_rig_states(5)
    assert list(rig.rig_state.homed) == [True] * 5 and rig.rig_state.enabled
    # outside the tare state, Tare is refused with the reason and moves nothing
    refused = rig.call(rig.tare_client, Tare.Request(samples=10, forces=True, angles=True))
    assert not refused.success and "tare needs the tare state" in refused.message
    answer = rig.call(rig.tare_state_client, SetBool.Request(data=True))
    assert answer.success, answer.message
    rig.wait(lambda: not rig.rig_state.enabled, STATE_TIMEOUT, "drives off in the tare state")
    _fixtures(rig, True)
    rig.wait_rig_states(20)
    assert rig.rig_state.bus_state != RigState.BUS_FAULT
    tare = rig.call(rig.tare_client, Tare.Request(samples=SAMPLES, forces=True, angles=True))
    assert tare.success, tare.message
    print(tare.message)
    assert tare.samples == SAMPLES
    imp = truth.imperfections
    f_err = np.array(tare.force_offsets) - np.array(imp.force_offset)
    a_err = np.array(tare.angle_offsets) - np.array(imp.angle_offset)
    assert np.all(np.abs(f_err) <= 4.0 * np.array(tare.force_std) / math.sqrt(SAMPLES) + FORCE_COUNT / 2), f_err
    assert np.all(np.abs(a_err) <= 4.0 * np.array(tare.angle_std) / math.sqrt(SAMPLES) + ANGLE_COUNT / 2), a_err
    # RigState carries the corrected values: zero force and pose in the tare state, to the noise
    assert np.max(np.abs(rig.rig_state.leg_forces)) < 3.0 and abs(rig.rig_state.pitch) < 1e-3
    _fixtures(rig, False)
    answer = rig.call(rig.tare_state_client, SetBool.Request(data=False))
    assert answer.success, answer.message
    rig.wait(lambda: rig.rig_state.enabled and rig.rig_state.bus_state != RigState.BUS_FAULT, STATE_TIMEOUT,
             "the rig enabled after the tare state")


def test_home_service_rehomes_every_drive_and_the_rig_runs_again(commissioning):
    rig = commissioning
    answer = rig.call(rig.home_client, Trigger.Request(), timeout=60.0)
    assert answer.success, answer.message
    print(answer.message)
    assert answer.message.count(" homed in ") == 5
    rig.wait(lambda: rig.rig_state.enabled, STATE_TIMEOUT, "the rig enabled after homing")
    rig.wait_rig_states(20)
    assert list(rig.rig_state.homed) == [True] * 5 and rig.rig_state.bus_state != RigState.BUS_FAULT
