"""Fault injection into the simulated rig (vsm_sim.devices.SimRig), at the level a real rig fails.

  frames   drop_frames / delay_frames (what the devices send), drop_received (what they receive),
           by COB-ID or by node, with a probability (seeded RNG: reproducible);
  sensors  stick_sensor (the reading freezes), disconnect_sensor (it reads 0), noisy_sensor (Gaussian
           noise of a given std);
  drives   drive_fault (FAULT with EMCY, optionally persistent until cleared), encoder_offset;
  nodes    heartbeat_loss (a node's heartbeat stops), silence_node (a node stops sending anything);
  bus      error_frames (SocketCAN-style error frames), bus_off (bus-off error frame, then nothing
           gets through), cable_pulled (nothing gets through either way).

Every injection returns a handle; `clear(handle)` removes one, `clear()` all of them. The hooks run
in the bus threads and keep their work small.
"""
from __future__ import annotations

import heapq
import itertools
import math
import numbers
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import can
import numpy as np

from vsm_control.canbus.network import CAN_ERR_BUSERROR, CAN_ERR_BUSOFF, CAN_ERR_PROT

from .devices import SimRig

SYNC_COB_ID = 0x80
NODE_ID_MASK = 0x7F


def node_frames(node_id: int) -> Callable[[int], bool]:
    """Matcher of every frame a node sends (EMCY, TPDOs, SDO responses, heartbeat)."""
    return lambda cob: cob > SYNC_COB_ID and cob & NODE_ID_MASK == node_id


def cob_ids(*ids: int) -> Callable[[int], bool]:
    wanted = frozenset(ids)
    return lambda cob: cob in wanted


def any_frame(cob: int) -> bool:
    return True


@dataclass
class _Rule:
    kind: str                       # "drop_tx", "delay_tx", "drop_rx"
    match: Callable[[int], bool]
    probability: float = 1.0
    delay: float = 0.0
    jitter: float = 0.0
    hits: int = 0


@dataclass
class _Handle:
    id: int
    description: str
    undo: Callable[[], None] = field(repr=False, default=lambda: None)
    parts: tuple = ()                 # handles of the rules a compound fault is made of


class FaultInjector:
    """Attach to a SimRig; all faults act on the real frames on the bus."""

    def __init__(self, rig: SimRig, seed: int = 0):
        self.rig = rig
        self.rng = np.random.default_rng(seed)
        self._rules: dict[int, _Rule] = {}
        self._handles: dict[int, _Handle] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._delayed: list[tuple[float, int, int, bytes]] = []
        self._delay_wake = threading.Condition(self._lock)
        self._delay_thread: threading.Thread | None = None
        self._closed = False
        rig.network.tx_hook = self._on_tx
        rig.network.rx_hook = self._on_rx

    # ---- hooks --------------------------------------------------------------------------------
    def _hit(self, rule: _Rule) -> bool:
        return rule.probability >= 1.0 or self.rng.random() < rule.probability

    def _on_tx(self, cob: int, data: bytes) -> bool:
        for rule in list(self._rules.values()):
            if rule.kind == "drop_tx" and rule.match(cob) and self._hit(rule):
                rule.hits += 1
                return True
            if rule.kind == "delay_tx" and rule.match(cob) and self._hit(rule):
                rule.hits += 1
                delay = rule.delay + (self.rng.uniform(0.0, rule.jitter) if rule.jitter else 0.0)
                self._schedule(time.monotonic() + delay, cob, data)
                return True
        return False

    def _on_rx(self, cob: int, data: bytes) -> bool:
        for rule in list(self._rules.values()):
            if rule.kind == "drop_rx" and rule.match(cob) and self._hit(rule):
                rule.hits += 1
                return True
        return False

    def _schedule(self, due: float, cob: int, data: bytes) -> None:
        with self._lock:
            heapq.heappush(self._delayed, (due, next(self._ids), cob, data))
            if self._delay_thread is None:
                self._delay_thread = threading.Thread(target=self._deliver, name="sim-delayed-frames", daemon=True)
                self._delay_thread.start()
            self._delay_wake.notify()

    def _deliver(self) -> None:
        while True:
            with self._lock:
                while not self._closed and (not self._delayed or self._delayed[0][0] > time.monotonic()):
                    timeout = None if not self._delayed else max(0.0, self._delayed[0][0] - time.monotonic())
                    self._delay_wake.wait(timeout)
                if self._closed:
                    return
                _, _, cob, data = heapq.heappop(self._delayed)
            try:
                self.rig.network.send_now(cob, data)
            except Exception:  # bus closed meanwhile
                pass

    def _add_rule(self, rule: _Rule, description: str) -> _Handle:
        handle = _Handle(next(self._ids), description)
        self._rules[handle.id] = rule
        handle.undo = lambda: self._rules.pop(handle.id, None)
        self._handles[handle.id] = handle
        return handle

    def _add_undo(self, description: str, undo: Callable[[], None]) -> _Handle:
        handle = _Handle(next(self._ids), description, undo)
        self._handles[handle.id] = handle
        return handle

    @staticmethod
    def _matcher(cob: int | tuple[int, ...] | None, node: int | None) -> Callable[[int], bool]:
        if cob is not None:
            return cob_ids(*((cob,) if isinstance(cob, int) else cob))
        if node is not None:
            return node_frames(node)
        return any_frame

    # ---- frames -------------------------------------------------------------------------------
    def drop_frames(self, cob: int | tuple[int, ...] | None = None, node: int | None = None,
                    probability: float = 1.0) -> _Handle:
        """Frames the devices send are lost (with `probability`)."""
        return self._add_rule(_Rule("drop_tx", self._matcher(cob, node), probability),
                              f"drop tx cob={cob} node={node} p={probability}")

    def delay_frames(self, delay: float, cob: int | tuple[int, ...] | None = None, node: int | None = None,
                     jitter: float = 0.0, probability: float = 1.0) -> _Handle:
        """Frames the devices send arrive `delay` (+ uniform jitter) seconds late."""
        return self._add_rule(_Rule("delay_tx", self._matcher(cob, node), probability, delay, jitter),
                              f"delay tx {delay}s+{jitter}s cob={cob} node={node}")

    def drop_received(self, cob: int | tuple[int, ...] | None = None, probability: float = 1.0) -> _Handle:
        """Frames to the devices (SYNC, RPDOs, SDO, NMT) are lost before they see them."""
        return self._add_rule(_Rule("drop_rx", self._matcher(cob, None), probability),
                              f"drop rx cob={cob} p={probability}")

    def rule_hits(self, handle: _Handle) -> int:
        """Frames a rule (or every rule of a compound fault) has dropped or delayed so far."""
        rule = self._rules.get(handle.id)
        return (0 if rule is None else rule.hits) + sum(self.rule_hits(p) for p in handle.parts)

    # ---- sensors ------------------------------------------------------------------------------
    def _channel(self, channel: str) -> None:
        names = sorted(ch.name for ch in self.rig.module.channels.values())
        if channel not in names:
            raise ValueError(f"unknown sensor channel {channel!r} (one of {names})")

    def stick_sensor(self, channel: str) -> _Handle:
        """The channel's reading freezes at the next sample after the injection."""
        self._channel(channel)
        module = self.rig.module
        frozen = {}

        def stuck(value: float) -> float:
            return frozen.setdefault("value", value)

        module.modifiers[channel] = stuck
        return self._add_undo(f"stuck {channel}", lambda: module.modifiers.pop(channel, None))

    def disconnect_sensor(self, channel: str, reading: float = 0.0) -> _Handle:
        """The channel's sensor is cut off its amplifier: the reading stays at `reading` (0: a bridge
        amplifier's output with the bridge open), whatever the rig does."""
        self._channel(channel)
        reading = float(reading)
        module = self.rig.module
        module.modifiers[channel] = lambda value: reading
        return self._add_undo(f"disconnected {channel}", lambda: module.modifiers.pop(channel, None))

    def noisy_sensor(self, channel: str, std: float) -> _Handle:
        """White Gaussian noise of `std` (SI units of the channel, finite and >= 0) on top of the reading."""
        self._channel(channel)
        std = float(std)
        if not (math.isfinite(std) and std >= 0.0):
            raise ValueError(f"noise std must be finite and >= 0, got {std!r}")
        module = self.rig.module
        rng = np.random.default_rng(self.rng.integers(1 << 31))
        module.modifiers[channel] = lambda value: value + float(rng.normal(0.0, std))
        return self._add_undo(f"noisy {channel} std={std}", lambda: module.modifiers.pop(channel, None))

    # ---- drives and nodes ---------------------------------------------------------------------
    def drive_fault(self, drive: str, emcy_code: int = 0x2310, persistent: bool = False) -> _Handle:
        """The drive trips (default 0x2310, continuous overcurrent): FAULT + EMCY. A transient fault
        can be reset by the master at once; a persistent one only after clear()."""
        if isinstance(emcy_code, bool) or not isinstance(emcy_code, numbers.Integral) or not 0 <= emcy_code <= 0xFFFF:
            raise ValueError(f"EMCY code must be an integer in 0..0xFFFF, got {emcy_code!r}")
        sim_drive = self.rig.drive(drive)
        with self.rig._lock:
            sim_drive.inject_fault(emcy_code)
            if not persistent:
                sim_drive.clear_fault_condition()
        return self._add_undo(f"drive fault {drive} 0x{emcy_code:04X}", sim_drive.clear_fault_condition)

    def encoder_offset(self, drive: str, offset: float) -> _Handle:
        """The drive's position encoder reads `offset` [m] off (slipped coupling, lost counts)."""
        sim_drive = self.rig.drive(drive)
        sim_drive.encoder_offset = float(offset)
        return self._add_undo(f"encoder offset {drive} {offset} m", lambda: setattr(sim_drive, "encoder_offset", 0.0))

    def heartbeat_loss(self, node_id: int) -> _Handle:
        """The node's heartbeat stops (everything else keeps working)."""
        return self.drop_frames(cob=0x700 + node_id)

    def silence_node(self, node_id: int) -> _Handle:
        """The node sends nothing at all any more (lost power or cable to that node)."""
        return self.drop_frames(node=node_id)

    # ---- bus ----------------------------------------------------------------------------------
    def error_frames(self, count: int, flags: int = CAN_ERR_PROT | CAN_ERR_BUSERROR) -> None:
        """`count` (an integer >= 0) error frames as a SocketCAN controller reports them (error class in the id)."""
        if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 0:
            raise ValueError(f"error-frame count must be an integer >= 0, got {count!r}")
        for _ in range(count):
            self.rig.network.bus.send(can.Message(is_error_frame=True, arbitration_id=flags,
                                                  is_extended_id=False, data=bytes(8)))

    def bus_off(self) -> _Handle:
        """The controller reports bus-off; after it no frame gets through until clear()."""
        self.error_frames(1, CAN_ERR_BUSOFF)
        tx = self.drop_frames()
        rx = self.drop_received()
        handle = self._add_undo("bus-off", lambda: (self.clear(tx), self.clear(rx)))
        handle.parts = (tx, rx)
        return handle

    def cable_pulled(self) -> _Handle:
        """Nothing gets through in either direction."""
        tx = self.drop_frames()
        rx = self.drop_received()
        handle = self._add_undo("cable pulled", lambda: (self.clear(tx), self.clear(rx)))
        handle.parts = (tx, rx)
        return handle

    # ---- removal ------------------------------------------------------------------------------
    def clear(self, handle: _Handle | None = None) -> None:
        handles = [handle] if handle is not None else list(self._handles.values())
        for h in handles:
            if h is None:
                continue
            self._handles.pop(h.id, None)
            h.undo()

    def close(self) -> None:
        self.clear()
        with self._lock:
            self._closed = True
            self._delay_wake.notify_all()
        if self.rig.network.tx_hook == self._on_tx:
            self.rig.network.tx_hook = None
            self.rig.network.rx_hook = None
