"""Limits that are never crossed, checked against the simulated rig's own truth (vsm_sim/true_state):
the `vsm_sim rig` process (dynamic model, sensor noise) and the driver on the remote bridge at 10 ms,
each its own process over DDS; this test node commands the driver directly (ActuatorCommand,
LoadCommand), standing in for the controller, which is not started.

  strokes   each leg, then all legs at once, commanded to both ends of their stroke with the load
            unit holding the ankle: the driver's soft limits (0.9 x 500 N, 0.9 x 10 bar, load-unit
            force) stop the spindles; the TRUE leg force stays <= 500 N, the pressure <= 10 bar,
            and the driver never faults on a limit;
  loads     the load unit's extreme allowed commands (+-500 N per leg, the four corners; large torques;
            leg positions at the stroke ends): what would overload the VSM or leave the work range
            is refused, the rest applied; the true forces and the pose stay inside;
  re-enable after deactivate/activate, with the old far target still being commanded: the spindles move
            <= 0.5 mm over the slow start after the drives are enabled again (its first 0.75 s as
            this test sees it), the load unit is reported in position hold.
Tolerances: the limits themselves (no slack: the soft limits leave 10 %).
"""
import math
import time

import numpy as np
import pytest

from support.rig_system import rig_system
from support.truth_watch import DirectCommands, TruthWatch, start_system
from vsm_control.driver.safety import load_safety_limits
from vsm_control.model import kinematics
from vsm_interfaces.msg import LoadCommand, RigState

pytestmark = pytest.mark.integration

FAULT_TIMEOUT = 10.0     # [s]
NO_JUMP = 5e-4           # [m] over the slow start after re-enable (0.4 mm/s x 1 s; a jump is 0.5 mm a cycle)
SLOW_START_MARGIN = 0.25  # [s] of the slow start not watched (the enable is seen late: RigState, truth)
LEG_MOVE_TIME = 4.0      # [s] a full stroke (120 mm) takes 2.4 s at 0.05 m/s
SETTLE_TIME = 3.0        # [s]


@pytest.fixture(scope="module")
def limits():
    return load_safety_limits()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    with rig_system(tmp_path_factory.mktemp("rig_limits"),
                    start=lambda system: start_system(system, controller=False)) as system:
        system.watch = TruthWatch(system)
        system.cmd = DirectCommands(system)
        system.wait(lambda: system.watch.last is not None, 20.0, "the rig's true state")
        yield system


def _keep_sending(rig, send, seconds: float) -> None:
    """Call `send()` at about 100 Hz for `seconds` (the driver's command watchdog is 0.1 s)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        send()
        rig.spin(0.01)


def _recover_if_faulted(rig) -> None:
    if rig.rig_state.bus_state == RigState.BUS_FAULT or not rig.rig_state.enabled:
        rig.wait(lambda: rig.recover().success, FAULT_TIMEOUT, "a successful recover")
        rig.wait(lambda: rig.rig_state.enabled, FAULT_TIMEOUT, "enabled after recover")


@pytest.fixture
def neutral(rig, limits):
    """The rig enabled, the load unit holding the ankle at the neutral pose, actuators at home."""
    rig.inject("clear")
    _recover_if_faulted(rig)
    home = limits.params.zero_pose_lengths - np.array([law.deflection(0.0) for law in limits.params.laws])
    # free ankle (zero leg forces), actuators home: the ankle settles at the neutral pose
    _keep_sending(rig, lambda: (rig.cmd.load(LoadCommand.MODE_LEG_FORCE, leg_targets=(0.0, 0.0)),
                                rig.cmd.actuators(home)), SETTLE_TIME)
    _keep_sending(rig, lambda: (rig.cmd.load(LoadCommand.MODE_OFF), rig.cmd.actuators(home)), 0.5)
    assert rig.rig_state.enabled, rig.rig_state.fault_reason
    rig.watch.reset()
    yield home
    print(rig.watch.extremes.summary())


def _assert_inside(rig, limits):
    ex = rig.watch.extremes
    print(ex.summary(), "clamps seen:", sorted(rig.watch.clamps), "faults:", rig.watch.fault_reasons)
    assert ex.messages > 50, "no true state received"
    assert ex.violations(limits) == []
    assert rig.watch.fault_reasons == [], "the soft limits must stop the motion before the hard fault"


def test_each_leg_and_all_legs_across_their_strokes_stay_below_500_n(rig, neutral, limits):
    home = neutral
    lo, hi = limits.actuator_min, limits.actuator_max
    targets = []
    for i in range(3):
        for end in (lo[i], hi[i]):
            t = home.copy()
            t[i] = end
            targets.append(t)
    targets += [lo.copy(), hi.copy()]
    for t in targets:
        _keep_sending(rig, lambda: rig.cmd.actuators(t), LEG_MOVE_TIME)
        _keep_sending(rig, lambda: rig.cmd.actuators(home), LEG_MOVE_TIME)
        assert rig.rig_state.enabled, rig.rig_state.fault_reason
    _assert_inside(rig, limits)
    # the soft limits did the stopping (the strokes reach far beyond 500 N with the ankle held)
    assert any(c.endswith("force") or c.endswith("pressure") for c in rig.watch.clamps)


def test_load_unit_extremes_keep_the_vsm_and_the_pose_inside(rig, neutral, limits):
    f = limits.load_max_force
    lu = limits.params.load_unit
    commands = [(LoadCommand.MODE_LEG_FORCE, (0.0, 0.0), (sf * f, sg * f)) for sf in (1, -1) for sg in (1, -1)]
    commands += [(LoadCommand.MODE_TORQUE, (tb, tg), (0.0, 0.0)) for tb, tg in ((40.0, 0.0), (-40.0, 0.0),
                                                                             (0.0, 25.0), (0.0, -25.0))]
    commands += [(LoadCommand.MODE_LEG_POSITION, (0.0, 0.0), (a, b))
                 for a in (lu.limits.actuator_min[0], lu.limits.actuator_max[0])
                 for b in (lu.limits.actuator_min[1], lu.limits.actuator_max[1])]
    neutral_lengths = kinematics.load_unit_leg_lengths(lu, (0.0, 0.0))
    for mode, torque, legs in commands:
        _keep_sending(rig, lambda: rig.cmd.load(mode, torque, legs), SETTLE_TIME)
        assert rig.rig_state.enabled, rig.rig_state.fault_reason
        # back to the neutral pose by position (free ankle first when the last was a force)
        _keep_sending(rig, lambda: rig.cmd.load(LoadCommand.MODE_LEG_FORCE, leg_targets=(0.0, 0.0)), SETTLE_TIME)
        _keep_sending(rig, lambda: rig.cmd.load(LoadCommand.MODE_LEG_POSITION, leg_targets=neutral_lengths), 1.0)
    _assert_inside(rig, limits)


def test_re_enable_after_deactivate_does_not_jump_and_holds_the_load_unit(rig, neutral, limits):
    """deactivate (quick stop, brakes) while a far target is commanded, then activate with the same
    target still coming, as a controller's would: the drives start at their actual positions and
    the slow start keeps the motion within 0.5 mm while it lasts."""
    home = neutral
    far = home + np.array([0.005, -0.005, 0.005])
    sent = [0]

    def command():
        sent[0] += 1
        rig.cmd.actuators(far)
    _keep_sending(rig, command, 0.05)          # on its way to `far`
    assert rig.lifecycle.transition("deactivate")
    rig.wait(lambda: command() or rig.lifecycle.state() == "inactive", FAULT_TIMEOUT, "driver inactive")
    rig.lifecycle.bring_up(FAULT_TIMEOUT)
    seen = rig.rig_states_seen                 # a RigState of the new activation, not an old one
    rig.wait(lambda: command() or (rig.rig_states_seen > seen and rig.rig_state.enabled
                                   and rig.rig_state.bus_state != RigState.BUS_FAULT),
             FAULT_TIMEOUT, "enabled after activate")
    assert rig.rig_state.load_unit_mode == RigState.LOAD_UNIT_HOLD
    start = np.array(rig.watch.last.actuator_positions)
    moved = 0.0
    t0 = time.monotonic()
    # The window ends SLOW_START_MARGIN before the slow start does: this test sees the enable later
    # than the driver made it (RigState and the truth arrive after their cycle), so a window of the
    # full start_time would take in the first cycles at full speed after it.
    window = limits.soft.start_time - SLOW_START_MARGIN
    while time.monotonic() - t0 < window:         # the old far target keeps coming, as a controller's would
        command()
        rig.spin(0.01)
        moved = max(moved, float(np.max(np.abs(np.array(rig.watch.last.actuator_positions) - start))))
    print(f"largest spindle motion in the first {window:g} s after re-enable: {moved * 1e3:.3f} mm")
    assert moved <= NO_JUMP
    # then the command is followed again (toward `far`, as far as the soft limits let it go)
    gap = float(np.linalg.norm(start - far))
    rig.wait(lambda: command() or np.linalg.norm(np.array(rig.watch.last.actuator_positions) - far) < gap - 1e-3,
             15.0, "motion toward the target after the slow start")
    assert math.isfinite(moved)
