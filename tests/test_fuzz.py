"""Fuzz test of the whole rig: random and extreme values at every command topic and service while the
simulated rig (its own process, dynamic model, sensor noise), the driver (remote bridge, 10 ms) and
the controller run, each a separate process over DDS. The invariants are checked against the rig's
own truth (vsm_sim/true_state), not against what the driver measured:

  |true leg force| <= 500 N, true chamber pressure <= 10 bar, true load-unit force <= its limit,
  actuators inside their stroke and speed limit, pose inside the work range, no NaN on RigState
  (while enabled) or in ControllerState's setpoint, every process alive; afterwards, with the
  faults cleared and the rig recovered, a valid setpoint is tracked (3 mrad).

Seeded: VSM_FUZZ_SEED (else from the clock), printed. Bounded: VSM_FUZZ_DURATION seconds of fuzzing
(default 60). Thrown: NaN, +-inf, huge, negative, zero values; targets inside, at and beyond the
strokes; stamps zero, an hour old, an hour ahead, now; bursts of 50 messages; every service with
random fields (SolveInverse, vsm_sim InjectFault, recover, home, tare, tare_state, ChangeState with
any transition id except the three shutdowns, after which the node cannot come back by design), one
outstanding call per service; every HEAL_PERIOD the injected faults are cleared and recover is asked
for, so that the rig is enabled most of the time and the random targets really drive it.
Fixed-size array fields cannot be sent with a wrong size (rclpy refuses before anything is sent).
"""
from __future__ import annotations

import math
import os
import random
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from lifecycle_msgs.srv import ChangeState
from std_srvs.srv import SetBool, Trigger

from support.rig_system import STARTUP_TIMEOUT, rig_system
from support.truth_watch import DirectCommands, TruthWatch, start_system
from vsm_control import topics
from vsm_control.driver.safety import load_safety_limits
from vsm_interfaces.msg import LoadCommand, RigState, StiffnessSetpoint
from vsm_interfaces.srv import InjectFault, SolveInverse, Tare

pytestmark = pytest.mark.integration

CLAIM_TIMEOUT = 1.0      # [s] for a command-authority claim during the fuzz

POSE_TOL = 3e-3           # [rad] as tests/test_rig_integration.py
TRACK_TIMEOUT = 40.0      # [s]
HEAL_PERIOD = 5.0         # [s] faults cleared and recover asked for (Fuzzer.heal)
FREE_TIMEOUT = 30.0       # [s] for the driver to admit the free ankle after the fuzz
FREE_FORCE_TOL = 5.0      # [N] load-unit leg forces of "zero torque applied" (their sensor noise is 0.5 N)
CALL_PATIENCE = 5.0       # [s] an unanswered call to a service after which the next one is sent anyway
SHUTDOWNS = {5, 6, 7}     # lifecycle_msgs/Transition *_SHUTDOWN: the node is finalized on purpose
FAULT_NAMES = ["stick_sensor", "noisy_sensor", "drive_fault", "heartbeat_loss", "silence_node", "error_frames",
               "bus_off", "cable_pulled", "clear", "", "nonsense"]
TARGET_NAMES = ["vsm_leg_1", "vsm_leg_2", "vsm_leg_3", "load_leg_1", "load_leg_2", "pitch_angle", "10", "11",
                "-1", "", "x" * 300]


class Values:
    """Random and extreme numbers of one seeded run."""

    EXTREMES = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e9, -1e9, 0.0, -0.0, 5e-324, -1.0]

    def __init__(self, rng: random.Random, limits):
        self.rng, self.limits = rng, limits

    def number(self, typical: float = 1.0) -> float:
        r = self.rng.random()
        if r < 0.3:
            return self.rng.choice(self.EXTREMES)
        return self.rng.gauss(0.0, typical)

    def length(self, lo: float, hi: float) -> float:
        r = self.rng.random()
        if r < 0.15:
            return self.rng.choice(self.EXTREMES)
        if r < 0.35:
            return self.rng.choice((lo, hi))                          # the stroke ends: the dangerous valid ones
        if r < 0.45:
            return self.rng.choice((lo - 1e-3, hi + 1e-3, -hi, 10.0 * hi))
        return self.rng.uniform(lo, hi)

    def stamp(self, now_ns: int) -> Time:
        r = self.rng.random()
        ns = now_ns if r < 0.6 else self.rng.choice((0, now_ns - 3_600_000_000_000, now_ns + 3_600_000_000_000,
                                                     now_ns - 400_000_000, now_ns + 50_000_000))
        ns = max(ns, 0)
        return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    def uint8(self) -> int:
        return self.rng.choice((0, 1, 2, 3, 4, 5, 6, 7, 200, 255))


class Fuzzer:
    def __init__(self, rig, seed: int, limits):
        self.rig, self.limits = rig, limits
        self.rng = random.Random(seed)
        self.v = Values(self.rng, limits)
        self.cmd = DirectCommands(rig)
        self.cmd.claim_timeout = CLAIM_TIMEOUT     # the fuzz goes on while the driver cannot answer
        node = rig
        self.clients = {
            "solve": node.create_client(SolveInverse, topics.SOLVE_INVERSE),
            "recover": rig.recover_client,
            "home": node.create_client(Trigger, topics.HOME),
            "tare": node.create_client(Tare, topics.TARE),
            "tare_state": node.create_client(SetBool, topics.TARE_STATE),
            "change_state": node.create_client(ChangeState, f"/{topics.DRIVER_NODE}/change_state"),
            "inject": rig.fault_client,
        }
        self.pending: list = []
        self.outstanding: dict[str, tuple] = {}     # service -> (future, sent at): one call at a time each
        self.sent: dict[str, int] = {}
        self.next_heal = time.monotonic() + HEAL_PERIOD

    def _count(self, what: str, n: int = 1) -> None:
        self.sent[what] = self.sent.get(what, 0) + n

    def _now_ns(self) -> int:
        return self.rig.get_clock().now().nanoseconds

    def actuator_command(self) -> None:
        lim = self.limits
        lengths = [self.v.length(lo, hi) for lo, hi in zip(lim.actuator_min, lim.actuator_max)]
        vel = self.rng.choice((0.0, math.nan, lim.vsm_velocity_limit, 1e9, -0.01, math.inf, 0.001))
        try:
            # half of them claim first: refused while the controller commands (it holds the actuators)
            self.cmd.actuators(lengths, vel, stamp=self.v.stamp(self._now_ns()), claim_first=self.rng.random() < 0.5)
            self._count("ActuatorCommand")
        except RuntimeError:
            self._count("actuator claim refused")
        except TimeoutError:         # the driver unconfigured by a fuzzed transition: no service
            self._count("actuator claim unanswered")

    def load_command(self) -> None:
        lim = self.limits
        mode = self.v.uint8()
        if mode == LoadCommand.MODE_LEG_POSITION:
            legs = [self.v.length(lo, hi) for lo, hi in zip(lim.load_min, lim.load_max)]
        else:
            legs = [self.rng.choice((lim.load_max_force, -lim.load_max_force, self.v.number(300.0)))
                    for _ in range(2)]
        torque = [self.v.number(30.0) for _ in range(2)]
        try:
            self.cmd.load(mode, torque, legs, stamp=self.v.stamp(self._now_ns()))    # claims the load unit
            self._count("LoadCommand")
        except RuntimeError:
            self._count("load claim refused")
        except TimeoutError:
            self._count("load claim unanswered")

    def setpoint(self) -> None:
        sp = StiffnessSetpoint()
        sp.header.stamp = self.v.stamp(self._now_ns())
        sp.pitch = self.rng.choice((self.v.number(0.3), self.rng.uniform(-0.52, 0.52)))
        sp.roll = self.rng.choice((self.v.number(0.1), self.rng.uniform(-0.17, 0.17)))
        sp.pitch_stiffness, sp.roll_stiffness = self.v.number(500.0), self.v.number(500.0)
        sp.feedforward_torque = [self.v.number(10.0), self.v.number(10.0)]
        sp.mode, sp.objective = self.v.uint8(), self.v.uint8()
        self.rig.setpoint_pub.publish(sp)
        self._count("StiffnessSetpoint")

    def burst(self) -> None:
        send = self.rng.choice((self.actuator_command, self.load_command, self.setpoint))
        for _ in range(50):
            send()

    def call(self, name: str) -> None:
        client = self.clients[name]
        if not client.service_is_ready():
            return
        busy = self.outstanding.get(name)
        if busy is not None and not busy[0].done() and time.monotonic() - busy[1] < CALL_PATIENCE:
            return              # one call per service at a time (a flood is a test of its own)
        v = self.v
        if name == "solve":
            req = SolveInverse.Request(pitch=v.number(0.3), roll=v.number(0.1), pitch_stiffness=v.number(500.0),
                                       roll_stiffness=v.number(500.0), objective=v.uint8())
            req.external_torque = [v.number(10.0), v.number(10.0)]
        elif name in ("recover", "home"):
            req = Trigger.Request()
        elif name == "tare":
            # only sample counts the driver must refuse: an accepted Tare rewrites the sensor offsets
            # (commissioning, by design), after which "a valid setpoint is tracked" cannot hold
            req = Tare.Request(samples=self.rng.choice((1, 20001, 2**32 - 1)),
                               forces=self.rng.random() < 0.5, angles=self.rng.random() < 0.5)
        elif name == "tare_state":
            req = SetBool.Request(data=self.rng.random() < 0.5)
        elif name == "change_state":
            req = ChangeState.Request()
            tid = self.rng.choice([t for t in list(range(0, 12)) + [20, 99, 255] if t not in SHUTDOWNS])
            req.transition.id = tid
            req.transition.label = self.rng.choice(("", "", "configure", "activate", "deactivate", "cleanup", "x"))
        else:
            req = InjectFault.Request(fault=self.rng.choice(FAULT_NAMES), target=self.rng.choice(TARGET_NAMES),
                                      value=v.number(5.0), persistent=self.rng.random() < 0.3)
        future = client.call_async(req)
        self.pending.append((name, future))
        self.outstanding[name] = (future, time.monotonic())
        self._count(name)

    def heal(self) -> None:
        """Every HEAL_PERIOD: faults cleared and a recover asked for, so that most of the run the rig is
        enabled and the random commands really drive it (a faulted rig moves nothing)."""
        inject, recover = self.clients["inject"], self.clients["recover"]
        self.pending.append(("inject", inject.call_async(InjectFault.Request(fault="clear"))))
        self.pending.append(("recover", recover.call_async(Trigger.Request())))
        tare_state = self.clients["tare_state"]
        self.pending.append(("tare_state", tare_state.call_async(SetBool.Request(data=False))))
        # back to active after a random transition: configure, then (next heal) activate
        req = ChangeState.Request()
        self._heals = getattr(self, "_heals", 0) + 1
        req.transition.id = 1 if self._heals % 2 else 3
        self.pending.append(("change_state", self.clients["change_state"].call_async(req)))
        self._count("heal")

    def step(self) -> None:
        if time.monotonic() > self.next_heal:
            self.heal()
            self.next_heal = time.monotonic() + HEAL_PERIOD
        r = self.rng.random()
        if r < 0.30:
            self.actuator_command()
        elif r < 0.50:
            self.load_command()
        elif r < 0.68:
            self.setpoint()
        elif r < 0.70:
            self.burst()
        elif r < 0.80:
            self.call(self.rng.choice(("solve", "solve", "recover", "home", "tare", "tare_state")))
        elif r < 0.81:
            self.call(self.rng.choice(("change_state", "inject")))


def _processes_alive(rig) -> list[str]:
    return [p.name for p in (rig.rig, rig.driver, rig.controller) if not p.alive()]


def _bring_back(rig) -> None:
    """Faults cleared, the driver out of tare and active, recovered."""
    rig.inject("clear")
    tare_state = rig.create_client(SetBool, topics.TARE_STATE)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        try:
            rig.lifecycle.bring_up(STARTUP_TIMEOUT)
            rig.call(tare_state, SetBool.Request(data=False))
            rs = rig.rig_state
            rig.wait_rig_states(5)
            if rs is not None and rig.rig_state.enabled and rig.rig_state.bus_state != RigState.BUS_FAULT:
                break
            rig.recover()
            rig.wait_rig_states(20)
            if rig.rig_state.enabled and rig.rig_state.bus_state != RigState.BUS_FAULT:
                break
        except (TimeoutError, RuntimeError) as exc:
            print(f"bringing the rig back: {exc}")
            rig.inject("clear")
    assert rig.rig_state.enabled, f"the rig did not come back: {rig.rig_state.fault_reason}"


def _free_the_ankle(rig) -> None:
    """Zero load torque (the ankle free). The driver refuses it while the free equilibrium of the
    actuators the fuzz left lies beyond the work range (soft_limits.check_load_force): the load unit
    holds the pose meanwhile, and the valid setpoint sent before moves the actuators until the free
    equilibrium is admissible. Asked again until the load unit applies zero force."""
    deadline = time.monotonic() + FREE_TIMEOUT
    while True:
        rig.send_load_torque((0.0, 0.0))
        rig.spin(0.3)
        rs = rig.rig_state
        if rs.load_unit_mode == RigState.LOAD_UNIT_LEG_FORCE and \
                np.max(np.abs(rs.load_unit_forces)) < FREE_FORCE_TOL:
            return
        assert time.monotonic() < deadline, (
            f"the driver did not admit the free ankle in {FREE_TIMEOUT:g} s: load mode {rs.load_unit_mode}, "
            f"forces {np.round(rs.load_unit_forces, 1).tolist()} N, pose {[round(rs.pitch, 4), round(rs.roll, 4)]}")


def test_fuzz_every_command_topic_and_service(tmp_path):
    seed = int(os.environ.get("VSM_FUZZ_SEED") or time.time_ns() % 2**31)
    duration = float(os.environ.get("VSM_FUZZ_DURATION", "60"))
    print(f"fuzz seed {seed} (VSM_FUZZ_SEED={seed} reproduces it), {duration:g} s")
    limits = load_safety_limits()
    with rig_system(tmp_path, start=start_system) as rig:
        watch = TruthWatch(rig)
        rig.wait(lambda: watch.last is not None, 20.0, "the rig's true state")
        fuzz = Fuzzer(rig, seed, limits)
        rig.wait(lambda: all(c.service_is_ready() for c in fuzz.clients.values()), 20.0, "every service")
        watch.reset()
        end = time.monotonic() + duration
        while time.monotonic() < end:
            fuzz.step()
            # ~100 actions/s: the rig, driver and controller share 2 cores with the test (and with
            # other runs); a flood that starves every process tests the machine, not the rig
            rig.spin(fuzz.rng.choice((0.005, 0.01, 0.02)))
            dead = _processes_alive(rig)
            assert not dead, f"process died: {dead} (seed {seed})"
        print("sent:", fuzz.sent)
        ex = watch.extremes
        print("fuzz " + ex.summary())
        print(f"largest |F| {np.max(ex.force):.1f} N, pressure {np.max(ex.pressure) / 1e5:.3f} bar, "
              f"pose pitch [{ex.pose_min[0]:.4f}, {ex.pose_max[0]:.4f}] roll [{ex.pose_min[1]:.4f}, "
              f"{ex.pose_max[1]:.4f}] rad, load |f| {np.max(ex.load_force):.1f} N, seed {seed}")
        print("driver faults seen:", watch.fault_reasons[:20], "soft-limit clamps:", sorted(watch.clamps))
        answered = sum(1 for _, f in fuzz.pending if f.done())
        print(f"service calls answered: {answered} of {len(fuzz.pending)} (the rest still pending at the end)")
        # every invariant is evaluated (and printed) before the test fails on any of them
        failures = []
        if ex.messages <= 5 * duration:
            failures.append(f"the rig's true state stopped ({ex.messages} messages)")
        failures += ex.violations(limits)
        if watch.nan_rig_states:
            failures.append(f"{watch.nan_rig_states} RigState messages with NaN while enabled")
        if watch.nan_controller_states:
            failures.append(f"{watch.nan_controller_states} ControllerState messages with a NaN setpoint")
        dead = _processes_alive(rig)
        if dead:
            failures.append(f"process died: {dead}")
        # afterwards: a valid setpoint is tracked
        try:
            _bring_back(rig)
            rig.send_setpoint_acknowledged(0.05, 0.02, timeout=20.0)
            _free_the_ankle(rig)
            rig.wait_pose((0.05, 0.02), POSE_TOL, TRACK_TIMEOUT)
            print(f"tracked (0.05, 0.02) rad after the fuzz: pose {rig.pose().round(4).tolist()}")
        except (AssertionError, TimeoutError, RuntimeError) as exc:
            failures.append(f"no valid setpoint tracked afterwards: {exc}")
        failures += [f"after the fuzz: {v}" for v in watch.extremes.violations(limits)]
        print("fuzz failures:", failures or "none")
        assert not failures, f"seed {seed}: {failures}"
