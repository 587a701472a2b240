"""Simulated CANopen devices of the VSM rig, on canopen LocalNodes built from the same EDS files.

  SimDrive            CiA 402 drive: state machine (controlword -> statusword), cyclic synchronous
                      position (CSP) and torque (CST, leg force on these linear drives), software
                      position limits, fault with EMCY, heartbeat.
  SimMeasuringModule  CiA 404-style analogue inputs (5 leg forces, 2 angles) sampled on SYNC.
  SimRig              the devices plus a rig model (vsm_sim.rig_interface.RigModel) on one bus.

canopen's LocalNode only serves SDO and NMT; it has no PDO or SYNC handling and no NMT gating, so
this module does that: it reads the PDO configuration the driver wrote over SDO when the node
enters OPERATIONAL, applies received synchronous RPDOs at the next SYNC (CiA 301 7.2.2.2),
transmits the synchronous TPDOs on SYNC, and handles PDOs only in OPERATIONAL.

SYNC step (in the bus's receive thread), for SYNC n:
  1. sample the rig (its state at t_n) and send every synchronous TPDO;
  2. apply the RPDOs received since SYNC n-1 (controlword, targets) to the CiA 402 state machines;
  3. hand targets and power-stage states to the rig model and advance it by the time since its
     last step (capped at max_step). A SYNC that waited in the receive queue for more than a
     period (the host starved the process) is answered without a model step: the queued SYNCs get
     their TPDOs first, and the model catches up in one longer step.
So feedback leaves within microseconds of the SYNC, and the model is called from one thread only.

Units on the bus are device counts; the scales come from config/can_bus.yaml (vsm_control.canbus).
"""
from __future__ import annotations

import logging
import threading
import time
from typing import Callable

import can
import canopen
import numpy as np
from canopen.nmt import NMT_STATES

from vsm_control.canbus import cia402
from vsm_control.canbus.config import BusConfig, DeviceConfig, PdoEntry, object_dictionary
from vsm_control.canbus.devices import emcy_frame
from vsm_control.canbus.network import NOTIFIER_POLL, Frame
from vsm_control.canbus.pdo import PdoLayout, entry_from_mapping_value, layout_from_entries
from vsm_control.canbus.scaling import INT16_RANGE, sensor_counts_saturated

from .rig_interface import RigModel

logger = logging.getLogger(__name__)

PDO_NOT_VALID = 1 << 31
COB_ID_MASK = 0x7FF
NMT_OPERATIONAL = "OPERATIONAL"
NMT_RESET_NODE = 0x81
NMT_RESET_COMMUNICATION = 0x82
NMT_ENTER_PRE_OPERATIONAL = 0x80
EMCY_GENERIC_ERROR_BIT = 0x01
AI_STATUS_OVERRANGE = 0x02          # CiA 404 0x6150 bit 1: positive/negative overload
MODES_WITH_FOLLOWING = (cia402.MODE_CSP, cia402.MODE_CST)
HEARTBEAT_THREAD_TICK = 0.02        # [s] the heartbeat thread also runs the SYNC watchdog this often
# A drive with power on faults after this many missing SYNC periods (0x1006). Generous (0.5 s at
# 500 Hz): the simulator shares its machine, and a starved thread must not look like a lost master.
SYNC_LOSS_CYCLES = 250
EMCY_SYNC_LOSS = 0x8700             # CiA 301 EMCY "monitoring: sync controller"



# ---- network with a fault-injection hook and one heartbeat thread --------------------------------
class HeartbeatTask:
    """What canopen's NmtSlave expects from network.send_periodic (stop / update)."""

    def __init__(self, producer: "HeartbeatProducer", can_id: int, data: bytes, period: float):
        self.producer = producer
        self.can_id = can_id
        self.data = bytes(data)
        self.period = period
        self.stopped = False

    def stop(self) -> None:
        self.stopped = True
        self.producer.remove(self)

    def update(self, data) -> None:
        self.data = bytes(data)


class HeartbeatProducer:
    """Sends all simulated heartbeats from one thread (instead of one python-can task per node),
    through SimNetwork.send_message so that fault injection applies to them too."""

    def __init__(self, network: "SimNetwork"):
        self.network = network
        self._tasks: list[HeartbeatTask] = []
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = False
        self._thread: threading.Thread | None = None
        #: called on every pass of the thread (at least every TICK seconds): device watchdogs
        self.tick_hooks: list[Callable[[], None]] = []

    def add(self, task: HeartbeatTask) -> HeartbeatTask:
        with self._lock:
            self._tasks.append(task)
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="sim-heartbeat", daemon=True)
                self._thread.start()
        self._wake.set()
        return task

    def remove(self, task: HeartbeatTask) -> None:
        with self._lock:
            if task in self._tasks:
                self._tasks.remove(task)

    def _run(self) -> None:
        due: dict[int, float] = {}
        while not self._stop:
            now = time.monotonic()
            with self._lock:
                tasks = list(self._tasks)
            next_due = now + HEARTBEAT_THREAD_TICK
            for hook in list(self.tick_hooks):
                hook()
            for task in tasks:
                t = due.get(id(task), now)
                if t <= now:
                    try:
                        self.network.send_message(task.can_id, task.data)
                    except Exception as exc:  # bus closed or broken: keep the thread alive
                        logger.debug("heartbeat 0x%X not sent: %s", task.can_id, exc)
                    t = max(t + task.period, now)
                    due[id(task)] = t
                next_due = min(next_due, t)
            self._wake.wait(max(0.0, next_due - time.monotonic()))
            self._wake.clear()

    def stop(self) -> None:
        self._stop = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)


MAX_QUEUE_LAG = 1.0    # [s] a larger SYNC age means the timestamp is not comparable (not a backlog)


class SimNetwork(canopen.Network):
    """canopen Network whose transmissions pass a hook (fault injection) and whose periodic
    messages (heartbeats) come from one shared thread."""

    def __init__(self, bus: can.BusABC):
        super().__init__(bus)
        self.NOTIFIER_CYCLE = NOTIFIER_POLL
        #: tx_hook(can_id, data) -> True if it consumed the frame (dropped or queued for later).
        self.tx_hook: Callable[[int, bytes], bool] | None = None
        self.rx_hook: Callable[[int, bytes], bool] | None = None
        self.heartbeats = HeartbeatProducer(self)

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        data = bytes(data)
        hook = self.tx_hook
        if hook is not None and hook(can_id, data):
            return
        self.send_now(can_id, data, remote)

    def send_now(self, can_id: int, data: bytes, remote: bool = False) -> None:
        """Transmit bypassing the hook (used by the delayed-frame scheduler)."""
        if not self.bus:
            raise RuntimeError("Not connected to CAN bus")
        msg = Frame(arbitration_id=can_id, is_extended_id=can_id > 0x7FF, data=data, is_remote_frame=remote)
        with self.send_lock:
            self.bus.send(msg)

    def notify(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """Reception; `rx_hook(can_id, data) -> True` drops the frame before the devices see it."""
        hook = self.rx_hook
        if hook is not None and hook(can_id, bytes(data)):
            return
        super().notify(can_id, data, timestamp)

    def send_periodic(self, can_id: int, data, period: float, remote: bool = False) -> HeartbeatTask:
        return self.heartbeats.add(HeartbeatTask(self.heartbeats, can_id, bytes(data or b""), period))

    def disconnect(self) -> None:
        self.heartbeats.stop()
        super().disconnect()


# ---- common device part ---------------------------------------------------------------------------
class SimDevice:
    """A LocalNode plus PDO handling driven by the node's own object dictionary."""

    def __init__(self, network: SimNetwork, cfg: DeviceConfig):
        self.cfg = cfg
        self.network = network
        self.node = canopen.LocalNode(cfg.node_id, object_dictionary(cfg.eds, cfg.node_id))
        network.add_node(self.node)
        network.subscribe(0, self._on_nmt)
        self.rpdos: list[tuple[PdoLayout, int]] = []     # (layout, transmission type)
        self.tpdos: list[tuple[PdoLayout, int]] = []
        self._subscribed: list[tuple[int, Callable]] = []
        self._sync_count = 0
        self.silent = False             # set by fault injection: transmits nothing (device cut off)
        self.node.add_read_callback(self._on_sdo_read)
        self.node.add_write_callback(self._on_sdo_write)

    @property
    def name(self) -> str:
        return self.cfg.name

    @property
    def node_id(self) -> int:
        return self.cfg.node_id

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == NMT_OPERATIONAL

    def boot(self) -> None:
        """Power-on: boot-up message, PRE-OPERATIONAL, heartbeat from 0x1017 (CiA 301 7.3.2)."""
        self.reset_application()
        self.node.nmt.send_command(NMT_RESET_NODE)              # INITIALISING + boot-up frame
        self.node.nmt.send_command(NMT_ENTER_PRE_OPERATIONAL)   # starts the heartbeat producer

    def reset_application(self) -> None:
        """Overridden by devices with application state."""

    def od_raw(self, index: int, subindex: int = 0) -> int:
        """Stored raw value of an object (what the driver wrote over SDO, else the EDS value)."""
        var = self.node.object_dictionary.get_variable(index, subindex)
        data = self.node.data_store.get(index, {}).get(subindex)
        if data is not None:
            return var.decode_raw(data)
        return var.value if var.value is not None else var.default

    # -- NMT --
    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        command = data[0]
        if command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            # LocalNode only changes its state variable; a real node reboots and sends boot-up.
            if command == NMT_RESET_NODE:
                self.reset_application()
            self.node.nmt.send_command(NMT_RESET_NODE)
            self.node.nmt.send_command(NMT_ENTER_PRE_OPERATIONAL)
            self._unsubscribe_pdos()
        elif self.operational:
            self._load_pdo_configuration()
        else:
            self._unsubscribe_pdos()

    # -- PDO configuration from the object dictionary (as the driver wrote it over SDO) --
    def _read_pdo(self, com_index: int, map_index: int) -> tuple[PdoLayout, int] | None:
        cob = self.od_raw(com_index, 1)
        if cob & PDO_NOT_VALID:
            return None
        trans_type = self.od_raw(com_index, 2)
        count = self.od_raw(map_index, 0)
        entries: list[PdoEntry] = [entry_from_mapping_value(self.od_raw(map_index, sub))
                                   for sub in range(1, count + 1)]
        return layout_from_entries(cob & COB_ID_MASK, entries, self.node.object_dictionary), trans_type

    def _load_pdo_configuration(self) -> None:
        self._unsubscribe_pdos()
        od = self.node.object_dictionary
        self.rpdos = [p for n in range(4) if 0x1400 + n in od
                      for p in [self._read_pdo(0x1400 + n, 0x1600 + n)] if p is not None]
        self.tpdos = [p for n in range(4) if 0x1800 + n in od
                      for p in [self._read_pdo(0x1800 + n, 0x1A00 + n)] if p is not None]
        for layout, trans_type in self.rpdos:
            handler = self._make_rpdo_handler(layout, synchronous=trans_type <= 240)
            self.network.subscribe(layout.cob_id, handler)
            self._subscribed.append((layout.cob_id, handler))

    def _unsubscribe_pdos(self) -> None:
        for cob_id, handler in self._subscribed:
            try:
                self.network.unsubscribe(cob_id, handler)
            except (KeyError, ValueError):
                pass
        self._subscribed = []
        self.rpdos, self.tpdos = [], []

    def _make_rpdo_handler(self, layout: PdoLayout, synchronous: bool):
        indices = [(o.index, o.subindex) for o in layout.objects]

        def on_rpdo(can_id: int, data: bytearray, timestamp: float) -> None:
            if not self.operational:
                return
            try:
                values = layout.decode(data)
            except Exception:
                logger.warning("%s: malformed RPDO 0x%X (%d bytes)", self.name, can_id, len(data))
                return
            self.on_rpdo(dict(zip(indices, values)), synchronous)

        return on_rpdo

    def on_rpdo(self, values: dict[tuple[int, int], int], synchronous: bool) -> None:
        """Received RPDO values keyed by (index, subindex)."""

    # -- SYNC --
    def transmit_sync_tpdos(self) -> None:
        if not self.operational or self.silent:
            return
        self._sync_count += 1
        for layout, trans_type in self.tpdos:
            if trans_type <= 240 and self._sync_count % trans_type == 0:
                self.send_tpdo(layout)

    def send_tpdo(self, layout: PdoLayout) -> None:
        values = [self.object_value(o.index, o.subindex) for o in layout.objects]
        self.send(layout.cob_id, layout.encode(values))

    def send(self, cob_id: int, data: bytes) -> None:
        if self.silent:
            return
        try:
            self.network.send_message(cob_id, data)
        except Exception as exc:
            logger.debug("%s: frame 0x%X not sent: %s", self.name, cob_id, exc)

    def object_value(self, index: int, subindex: int) -> int:
        """Process value of a mapped object; devices override for their dynamic objects."""
        return self.od_raw(index, subindex)

    # -- SDO hooks --
    def dynamic_value(self, index: int, subindex: int) -> int | None:
        """Value of an object computed by the device (None: use the stored value)."""
        return None

    def _on_sdo_read(self, index: int, subindex: int, od) -> int | None:
        return self.dynamic_value(index, subindex)

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        """Overridden by devices that react to SDO writes."""


# ---- CiA 402 drive ----------------------------------------------------------------------------------
def _cw_command(cw: int) -> str:
    """Device command of a controlword (CiA 402 table 28), fault reset handled separately."""
    if cw & 0x0002 == 0:
        return "disable_voltage"
    if cw & 0x0006 == 0x0002:
        return "quick_stop"
    if cw & 0x0007 == 0x0006:
        return "shutdown"
    if cw & 0x000F == 0x0007:
        return "switch_on"
    if cw & 0x000F == 0x000F:
        return "enable_operation"
    return "none"


_TRANSITIONS = {
    (cia402.SWITCH_ON_DISABLED, "shutdown"): cia402.READY_TO_SWITCH_ON,                 # 2
    (cia402.READY_TO_SWITCH_ON, "switch_on"): cia402.SWITCHED_ON,                      # 3
    (cia402.READY_TO_SWITCH_ON, "enable_operation"): cia402.SWITCHED_ON,               # 3 (then 4)
    (cia402.READY_TO_SWITCH_ON, "disable_voltage"): cia402.SWITCH_ON_DISABLED,         # 7
    (cia402.READY_TO_SWITCH_ON, "quick_stop"): cia402.SWITCH_ON_DISABLED,              # 7
    (cia402.SWITCHED_ON, "enable_operation"): cia402.OPERATION_ENABLED,                # 4
    (cia402.SWITCHED_ON, "shutdown"): cia402.READY_TO_SWITCH_ON,                       # 6
    (cia402.SWITCHED_ON, "disable_voltage"): cia402.SWITCH_ON_DISABLED,                # 10
    (cia402.SWITCHED_ON, "quick_stop"): cia402.SWITCH_ON_DISABLED,                     # 10
    (cia402.OPERATION_ENABLED, "switch_on"): cia402.SWITCHED_ON,                       # 5
    (cia402.OPERATION_ENABLED, "shutdown"): cia402.READY_TO_SWITCH_ON,                 # 8
    (cia402.OPERATION_ENABLED, "disable_voltage"): cia402.SWITCH_ON_DISABLED,          # 9
    (cia402.OPERATION_ENABLED, "quick_stop"): cia402.QUICK_STOP_ACTIVE,                # 11
    (cia402.QUICK_STOP_ACTIVE, "disable_voltage"): cia402.SWITCH_ON_DISABLED,          # 12
    (cia402.QUICK_STOP_ACTIVE, "enable_operation"): cia402.OPERATION_ENABLED,          # 16
}
_VOLTAGE_STATES = (cia402.READY_TO_SWITCH_ON, cia402.SWITCHED_ON, cia402.OPERATION_ENABLED,
                   cia402.QUICK_STOP_ACTIVE, cia402.FAULT_REACTION_ACTIVE)


class SimDrive(SimDevice):
    """A CiA 402 drive; its actual values come from the rig model through SimRig."""

    def __init__(self, network: SimNetwork, cfg: DeviceConfig):
        super().__init__(network, cfg)
        self.position_scale = float(cfg.position_scale)   # [m/count]
        self.reset_application()

    def reset_application(self) -> None:
        self.state = cia402.SWITCH_ON_DISABLED     # NOT READY TO SWITCH ON passes at power-on
        self.controlword = 0
        self._applied_controlword = 0
        self.pending: dict[tuple[int, int], int] = {}
        self.mode = int(self.od_raw(cia402.MODES_OF_OPERATION))
        self.mode_display = self.mode
        self._mode_announced = self.mode
        self.target_counts = 0
        self.torque_target_counts = 0
        self.position_counts = 0
        self.torque_actual_counts = 0
        self.velocity_counts = 0
        self.error_code = 0
        self.error_register = 0
        self.fault_latched = False       # the fault condition is present (cleared by the injector)
        self.internal_limit = False
        self.hold_counts: int | None = None
        self.encoder_offset = 0.0        # [m] fault injection: a slipped / miscounted encoder
        # Parameters the cycle uses, cached from the object dictionary (refreshed on SDO writes).
        self.rated_force_mn = self.od_raw(cia402.MOTOR_RATED_TORQUE)
        self.position_limit_counts = [self.od_raw(cia402.SOFTWARE_POSITION_LIMIT, 1),
                                      self.od_raw(cia402.SOFTWARE_POSITION_LIMIT, 2)]

    # -- the rig side --
    @property
    def power_stage_following(self) -> bool:
        """True when the drive follows its target (OPERATION ENABLED in CSP/CST)."""
        return self.state == cia402.OPERATION_ENABLED and self.mode in MODES_WITH_FOLLOWING

    def update_actual(self, position_m: float, force_n: float | None, velocity_m_s: float) -> None:
        self.position_counts = int(round((position_m + self.encoder_offset) / self.position_scale))
        self.velocity_counts = int(round(velocity_m_s / self.position_scale))
        if force_n is not None and self.cfg.force_scale is not None:
            self.torque_actual_counts = min(max(round(force_n / self.force_scale_now()), INT16_RANGE[0]),
                                            INT16_RANGE[1])
        if not self.power_stage_following:
            self.hold_counts = None

    def force_scale_now(self) -> float:
        """[N per mille]: rated force from 0x6076 (mN) as the driver configured it."""
        return self.rated_force_mn * 1e-3 / 1000.0

    def position_target_m(self) -> float:
        """Position the drive holds or follows [m] (software limits applied)."""
        if self.power_stage_following and self.mode == cia402.MODE_CSP:
            lo, hi = self.position_limit_counts
            target = min(max(self.target_counts, lo), hi)
            self.internal_limit = target != self.target_counts
            return target * self.position_scale
        if self.hold_counts is None:
            self.hold_counts = self.position_counts
        return self.hold_counts * self.position_scale

    def force_target_n(self) -> float:
        return self.torque_target_counts * self.force_scale_now()

    # -- faults --
    def inject_fault(self, emcy_code: int, error_register: int = EMCY_GENERIC_ERROR_BIT) -> None:
        """Drive fault (e.g. 0x2310 overcurrent): FAULT REACTION ACTIVE, EMCY, then FAULT."""
        self.fault_latched = True
        self.error_code = emcy_code
        self.error_register = error_register
        self.state = cia402.FAULT_REACTION_ACTIVE
        self.send(0x80 + self.node_id, emcy_frame(emcy_code, error_register))

    def clear_fault_condition(self) -> None:
        """The cause is gone; a fault reset (controlword bit 7 edge) can now clear the FAULT."""
        self.fault_latched = False

    # -- PDO / SDO --
    def on_rpdo(self, values: dict[tuple[int, int], int], synchronous: bool) -> None:
        if synchronous:
            self.pending.update(values)        # applied at the next SYNC
        else:
            self._apply(values)

    def _apply(self, values: dict[tuple[int, int], int]) -> None:
        for (index, _sub), value in values.items():
            if index == cia402.TARGET_POSITION:
                self.target_counts = value
            elif index == cia402.TARGET_TORQUE:
                self.torque_target_counts = value
            elif index == cia402.MODES_OF_OPERATION:
                self._set_mode(value)
        if (cia402.CONTROLWORD, 0) in values:
            self.apply_controlword(values[(cia402.CONTROLWORD, 0)])

    def _set_mode(self, mode: int) -> None:
        if mode in (cia402.MODE_CSP, cia402.MODE_CST) and mode != self.mode:
            self.mode = mode
            self.hold_counts = None
        self.mode_display = self.mode

    def apply_sync(self) -> None:
        """SYNC: apply the RPDO values received since the previous SYNC; finish automatic transitions."""
        if self.state == cia402.FAULT_REACTION_ACTIVE:
            self.state = cia402.FAULT                  # transition 14 (reaction done: power off)
        pending, self.pending = self.pending, {}
        if pending:
            self._apply(pending)
        elif self.state != cia402.FAULT:
            self.apply_controlword(self.controlword)   # a held controlword keeps acting (3+4)

    def apply_controlword(self, cw: int) -> None:
        previous = self._applied_controlword
        self.controlword = cw
        self._applied_controlword = cw
        if self.state == cia402.FAULT:
            if cw & cia402.CW_FAULT_RESET_BIT and not previous & cia402.CW_FAULT_RESET_BIT \
                    and not self.fault_latched:
                self.state = cia402.SWITCH_ON_DISABLED                     # transition 15
                self.error_code = 0
                self.error_register = 0
                self.send(0x80 + self.node_id, emcy_frame(0x0000, 0))      # EMCY error reset
            return
        if self.state in (cia402.FAULT_REACTION_ACTIVE, cia402.NOT_READY_TO_SWITCH_ON):
            return
        new = _TRANSITIONS.get((self.state, _cw_command(cw)))
        if new is not None:
            if new == cia402.OPERATION_ENABLED:
                self.hold_counts = None
            self.state = new

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        value = od.decode_raw(data)
        if index == cia402.CONTROLWORD:
            self.apply_controlword(value)
        elif index == cia402.MODES_OF_OPERATION:
            self._set_mode(value)
        elif index == cia402.TARGET_POSITION:
            self.target_counts = value
        elif index == cia402.TARGET_TORQUE:
            self.torque_target_counts = value
        elif index == cia402.MOTOR_RATED_TORQUE:
            self.rated_force_mn = value
        elif index == cia402.SOFTWARE_POSITION_LIMIT and subindex in (1, 2):
            self.position_limit_counts[subindex - 1] = value

    @property
    def statusword(self) -> int:
        sw = cia402.STATE_STATUSWORD[self.state] | cia402.SW_REMOTE
        if self.state in _VOLTAGE_STATES:
            sw |= cia402.SW_VOLTAGE_ENABLED
        if self.power_stage_following:
            sw |= cia402.SW_FOLLOWS_COMMAND
        if self.internal_limit:
            sw |= cia402.SW_INTERNAL_LIMIT
        return sw

    def dynamic_value(self, index: int, subindex: int) -> int | None:
        if index == cia402.STATUSWORD:
            return self.statusword
        if index == cia402.POSITION_ACTUAL:
            return self.position_counts
        if index == cia402.VELOCITY_ACTUAL:
            return self.velocity_counts
        if index == cia402.TORQUE_ACTUAL:
            return self.torque_actual_counts
        if index == cia402.MODES_OF_OPERATION_DISPLAY:
            return self.mode_display
        if index == cia402.MODES_OF_OPERATION:
            return self.mode
        if index == cia402.ERROR_CODE:
            return self.error_code
        if index == cia402.ERROR_REGISTER:
            return self.error_register
        if index == cia402.CONTROLWORD:
            return self.controlword
        if index == cia402.TARGET_POSITION:
            return self.target_counts
        if index == cia402.TARGET_TORQUE:
            return self.torque_target_counts
        return None

    def object_value(self, index: int, subindex: int) -> int:
        value = self.dynamic_value(index, subindex)
        return self.od_raw(index, subindex) if value is None else value

    def transmit_event_tpdos(self) -> None:
        """Event-driven TPDOs (modes of operation display) when their value changed."""
        if not self.operational or self.silent or self.mode_display == self._mode_announced:
            return
        for layout, trans_type in self.tpdos:
            if trans_type > 240 and any(o.index == cia402.MODES_OF_OPERATION_DISPLAY for o in layout.objects):
                self.send_tpdo(layout)
        self._mode_announced = self.mode_display


# ---- measuring module -------------------------------------------------------------------------------
class SimMeasuringModule(SimDevice):
    """CiA 404-style analogue input module; 0x7130 sub n = channel n in device counts."""

    AI_INPUT_PV = 0x7130
    AI_DECIMAL_DIGITS_PV = 0x6132
    AI_STATUS = 0x6150

    def __init__(self, network: SimNetwork, cfg: DeviceConfig):
        super().__init__(network, cfg)
        self.channels = {c.subindex: c for c in cfg.channels}
        self.counts = {s: 0 for s in self.channels}
        self.status = {s: 0 for s in self.channels}
        self.decimal_digits = {s: self.od_raw(self.AI_DECIMAL_DIGITS_PV, s) for s in self.channels}
        #: per-channel modifiers from fault injection: name -> callable(true value) -> reading
        self.modifiers: dict[str, Callable[[float], float]] = {}

    def sample(self, values_by_name: dict[str, float]) -> None:
        for sub, ch in self.channels.items():
            value = values_by_name[ch.name]
            modifier = self.modifiers.get(ch.name)
            if modifier is not None:
                value = modifier(value)
            self.counts[sub], over = sensor_counts_saturated(value, 10.0 ** -self.decimal_digits[sub])
            self.status[sub] = AI_STATUS_OVERRANGE if over else 0

    def dynamic_value(self, index: int, subindex: int) -> int | None:
        if index == self.AI_INPUT_PV and subindex in self.counts:
            return self.counts[subindex]
        if index == self.AI_STATUS and subindex in self.status:
            return self.status[subindex]
        return None

    def object_value(self, index: int, subindex: int) -> int:
        value = self.dynamic_value(index, subindex)
        return self.od_raw(index, subindex) if value is None else value

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == self.AI_DECIMAL_DIGITS_PV and subindex in self.decimal_digits:
            self.decimal_digits[subindex] = od.decode_raw(data)


# ---- the rig on the bus -------------------------------------------------------------------------------
class SimRig:
    """Simulated drives and measuring module fed by a RigModel, answering on one python-can bus.

    `bus`: an open python-can bus (e.g. can.Bus(interface="virtual", channel=...)); by default one
    is opened from the configuration's interface/channel/bitrate. `max_step` caps the model step
    when SYNCs stop or stall [s] (default 5 cycles). `sensors`: an object with
    `read(model) -> readings` (leg_forces, load_unit_forces, pose, actuator_positions,
    load_unit_positions), e.g. vsm_sim.sensors.RigSensors, adding noise/offset/quantisation on top
    of the model's true state; without it the devices report the true state. Fault injection
    (vsm_sim.faults) acts on top of either.
    """

    def __init__(self, cfg: BusConfig, model: RigModel, bus: can.BusABC | None = None,
                 max_step: float | None = None, sensors=None):
        self.cfg = cfg
        self.model = model
        self.max_step = 5.0 * cfg.cycle_period if max_step is None else max_step
        self.sensors = sensors
        self._own_bus = bus is None
        if bus is None:
            bus = can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate)
        self.network = SimNetwork(bus)
        self.vsm_drives = [SimDrive(self.network, d) for d in cfg.vsm_drives]
        self.load_drives = [SimDrive(self.network, d) for d in cfg.load_drives]
        self.drives = self.vsm_drives + self.load_drives
        self.module = SimMeasuringModule(self.network, cfg.measuring_module)
        self.devices: list[SimDevice] = [*self.drives, self.module]
        self.network.subscribe(cfg.sync_cob_id, self._on_sync)
        self.network.heartbeats.tick_hooks.append(self._sync_watchdog)
        self._lock = threading.Lock()
        self._last_sync: float | None = None
        self._last_step: float | None = None     # monotonic time of the last model step
        self.model_steps_deferred = 0            # SYNCs answered without a model step (catching up)
        self.sync_count = 0
        self.model_step_s = 0.0           # duration of the last model step (diagnostics)
        self.started = False
        #: SYNC hooks of fault injection, called after the TPDOs of each SYNC.
        self.sync_hooks: list[Callable[[], None]] = []
        self._sent: dict[str, tuple] = {}          # last inputs handed to the model
        self.model_errors = 0
        self.last_model_error = ""
        self._read_model()

    # -- lifecycle --
    def start(self) -> "SimRig":
        """Connect to the bus and power the devices on (boot-up, heartbeats)."""
        if not self.started:
            self.network.connect()
            for dev in self.devices:
                dev.boot()
            with self._lock:
                self.module.sample(self._read_model())
            self.started = True
        return self

    def stop(self) -> None:
        """Power off: heartbeats stop, the bus connection closes (like pulling the cable)."""
        if self.started:
            self.started = False
            for dev in self.devices:
                dev.silent = True
            self.network.disconnect()

    def __enter__(self) -> "SimRig":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def drive(self, name: str) -> SimDrive:
        for d in self.drives:
            if d.name == name:
                return d
        raise KeyError(name)

    # -- SYNC --
    def _read_model(self) -> dict[str, float]:
        m = self.model
        src = m if self.sensors is None else self.sensors.read(m)
        q_a = [float(v) for v in src.actuator_positions]
        v_a = [float(v) for v in m.actuator_velocities]
        lu_pos = [float(v) for v in src.load_unit_positions]
        lu_force = [float(v) for v in src.load_unit_forces]
        for d in self.vsm_drives:
            d.update_actual(q_a[d.cfg.leg], None, v_a[d.cfg.leg])
        for d in self.load_drives:
            d.update_actual(lu_pos[d.cfg.leg], lu_force[d.cfg.leg], 0.0)
        forces = [float(v) for v in src.leg_forces]
        pose = [float(v) for v in src.pose]
        values = {}
        for ch in self.module.channels.values():
            if ch.quantity == "vsm_leg_force":
                v = forces[ch.leg]
            elif ch.quantity == "load_leg_force":
                v = lu_force[ch.leg]
            elif ch.quantity == "pitch":
                v = pose[0]
            else:
                v = pose[1]
            values[ch.name] = float(v)
        return values

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        now = time.monotonic()
        with self._lock:
            self.sync_count += 1
            # 1. feedback sampled at this SYNC
            self.module.sample(self._read_model())
            for dev in self.devices:
                dev.transmit_sync_tpdos()
            for hook in list(self.sync_hooks):
                hook()
            # 2. RPDOs of the last cycle take effect
            for d in self.drives:
                d.apply_sync()
                d.transmit_event_tpdos()
            # 3. model advances over the coming cycle, unless this SYNC waited in the receive queue
            #    longer than a period (the host starved this process): then answer the SYNCs first
            #    and catch up with one longer step (at most max_step) once the queue is drained.
            self._last_sync = now
            queued = time.time() - timestamp      # bus timestamps are epoch seconds (virtual, socketcan)
            behind = self.cfg.cycle_period < queued < MAX_QUEUE_LAG
            if self._last_step is None:
                self._last_step = now - self.cfg.cycle_period
            if behind and now - self._last_step < self.max_step:
                self.model_steps_deferred += 1
                return
            dt = min(now - self._last_step, self.max_step)
            self._last_step = now
            t0 = time.perf_counter()
            try:
                self._command_model()
                self.model.step(dt)
            except Exception as exc:        # a model refusing an input or diverging: keep the bus alive
                self.model_errors += 1
                self.last_model_error = f"{type(exc).__name__}: {exc}"
                logger.error("rig model: %s", self.last_model_error)
            self.model_step_s = time.perf_counter() - t0

    def _sync_watchdog(self) -> None:
        """A drive with its power stage on (OPERATION ENABLED / QUICK STOP ACTIVE) faults when the
        SYNC stops for SYNC_LOSS_CYCLES periods of its 0x1006 (the master is gone: driver process
        killed, cable pulled): CiA 402 fault reaction, EMCY 0x8700."""
        last = self._last_sync
        if last is None:
            return
        now = time.monotonic()
        with self._lock:
            for d in self.drives:
                period = d.od_raw(cia402.COMMUNICATION_CYCLE_PERIOD) * 1e-6
                if period > 0 and d.state in (cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE) \
                        and now - last > SYNC_LOSS_CYCLES * period:
                    d.inject_fault(EMCY_SYNC_LOSS)
                    d.clear_fault_condition()          # resettable once the SYNC is back
                    d.state = cia402.FAULT             # no SYNC to finish the reaction: power off now

    def _command_model(self) -> None:
        """Targets and power-stage states to the model; a setter is only called when its input
        changed (the model validates every call, and at rest nothing changes)."""
        m = self.model
        enabled = tuple([d.power_stage_following for d in self.drives] + [False] * (2 - len(self.load_drives)))
        if enabled != self._sent.get("enabled"):
            m.set_drives_enabled(np.array(enabled, dtype=bool))
            self._sent["enabled"] = enabled
        targets = tuple(d.position_target_m() for d in self.vsm_drives)
        if targets != self._sent.get("targets"):
            m.set_actuator_targets(np.array(targets))
            self._sent["targets"] = targets
        if self.load_drives:
            if all(d.power_stage_following and d.mode == cia402.MODE_CST for d in self.load_drives):
                load = ("force", tuple(d.force_target_n() for d in self.load_drives))
            else:
                # Mixed or position: a drive not in force mode holds/follows its position.
                load = ("position", tuple(d.position_target_m() for d in self.load_drives))
            if load != self._sent.get("load"):
                m.set_load_unit_targets(np.array(load[1]), load[0])
                self._sent["load"] = load

    def nmt_states(self) -> dict[str, str]:
        return {d.name: NMT_STATES.get(d.node.nmt._state, "?") for d in self.devices}
