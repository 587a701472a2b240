"""The driver's side of the rig bus: one python-can bus, one canopen Network, the rig's devices.

`RigBus.open()` connects (any python-can interface: virtual, socketcan, pcan, kvaser, remote; only
interface/channel/bitrate differ) and creates the device wrappers; `configure()` does all SDO
work (presence, identity, heartbeat, PDOs, modes); `send_sync()`/`send()` are the cyclic
primitives of the cycle thread. Error frames and a dead receive thread are reported by
`BusErrorMonitor` (canopen's own listener drops error frames).
"""
from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Callable

import can
import canopen

from .busload import BusLoad, check_bus_load
from .config import BusConfig
from .devices import RemoteDrive, RemoteMeasuringModule

logger = logging.getLogger(__name__)

# SocketCAN error class bits in the identifier of an error frame (linux/can/error.h).
CAN_ERR_TX_TIMEOUT = 0x001
CAN_ERR_LOSTARB = 0x002
CAN_ERR_CRTL = 0x004
CAN_ERR_PROT = 0x008
CAN_ERR_TRX = 0x010
CAN_ERR_ACK = 0x020
CAN_ERR_BUSOFF = 0x040
CAN_ERR_BUSERROR = 0x080
CAN_ERR_RESTARTED = 0x100

NMT_START = 0x01
NMT_ENTER_PRE_OPERATIONAL = 0x80
NMT_BROADCAST = 0
#: [s] receive-thread poll period when the bus is idle (canopen's default 1 s delays shutdown by 1 s)
NOTIFIER_POLL = 0.05


class Frame(can.Message):
    """A can.Message with a cheap deep copy. python-can's virtual bus deep-copies every frame for
    every receiver, and the generic copy machinery for the bytearray costs ~10 us per frame; the
    copy here holds the same fields with the data in a new bytearray. On real interfaces the
    class is just a can.Message."""

    __slots__ = ()

    def __deepcopy__(self, memo) -> can.Message:
        return can.Message(timestamp=self.timestamp, arbitration_id=self.arbitration_id,
                           is_extended_id=self.is_extended_id, is_remote_frame=self.is_remote_frame,
                           is_error_frame=self.is_error_frame, channel=self.channel, dlc=self.dlc,
                           data=bytearray(self.data), is_fd=self.is_fd, is_rx=self.is_rx,
                           bitrate_switch=self.bitrate_switch, error_state_indicator=self.error_state_indicator)


class BusErrorMonitor(can.Listener):
    """Counts error frames (monotonic stamps), flags bus-off and receive-thread failures."""

    def __init__(self, window: float, clock: Callable[[], float] = time.monotonic):
        self._clock = clock
        self.window = window
        self._stamps: deque[float] = deque()
        self._lock = threading.Lock()
        self.total = 0
        self.bus_off_at: float | None = None
        self.receive_error: BaseException | None = None
        self.send_errors = 0
        self.last_send_error: str = ""

    def on_message_received(self, msg: can.Message) -> None:
        if not msg.is_error_frame:
            return
        now = self._clock()
        with self._lock:
            self.total += 1
            self._stamps.append(now)
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self.bus_off_at = now

    def on_error(self, exc: Exception) -> None:
        self.receive_error = exc

    def recent(self, now: float | None = None) -> int:
        """Error frames within the last `window` seconds."""
        now = self._clock() if now is None else now
        with self._lock:
            while self._stamps and now - self._stamps[0] > self.window:
                self._stamps.popleft()
            return len(self._stamps)

    def note_send_error(self, exc: BaseException) -> None:
        self.send_errors += 1
        self.last_send_error = f"{type(exc).__name__}: {exc}"

    def clear(self) -> None:
        with self._lock:
            self._stamps.clear()
            self.bus_off_at = None
        self.receive_error = None
        self.last_send_error = ""


class RigBus:
    """Owner of the bus connection and the device wrappers."""

    def __init__(self, cfg: BusConfig, clock: Callable[[], float] = time.monotonic,
                 check_load: bool = True):
        self.cfg = cfg
        self.clock = clock
        # The configuration is refused before anything touches the bus.
        self.load: BusLoad = check_bus_load(cfg) if check_load else None
        self.network: canopen.Network | None = None
        self.errors = BusErrorMonitor(cfg.error_window, clock)
        self.drives: list[RemoteDrive] = []
        self.vsm_drives: list[RemoteDrive] = []
        self.load_drives: list[RemoteDrive] = []
        self.module: RemoteMeasuringModule | None = None
        self._sync_msg = Frame(arbitration_id=cfg.sync_cob_id, is_extended_id=False, data=b"")

    @property
    def is_open(self) -> bool:
        return self.network is not None

    @property
    def devices(self) -> list:
        return [*self.drives, self.module] if self.module is not None else list(self.drives)

    def open(self) -> None:
        """Connect to the bus and create the device wrappers (no traffic yet besides listening)."""
        if self.network is not None:
            return
        bus = can.Bus(interface=self.cfg.interface, channel=self.cfg.channel, bitrate=self.cfg.bitrate)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = NOTIFIER_POLL
        network.listeners.append(self.errors)
        try:
            network.connect()
            self.vsm_drives = [RemoteDrive(network, d, self.cfg, self.clock) for d in self.cfg.vsm_drives]
            self.load_drives = [RemoteDrive(network, d, self.cfg, self.clock) for d in self.cfg.load_drives]
            self.drives = self.vsm_drives + self.load_drives
            self.module = RemoteMeasuringModule(network, self.cfg.measuring_module, self.cfg, self.clock)
        except Exception:
            network.disconnect()
            raise
        self.network = network
        logger.info("opened %s (%s)", bus.channel_info, self.load.describe() if self.load else "load not checked")

    def configure(self, vsm_position_limits: list[tuple[float, float]] | None = None,
                  load_position_limits: list[tuple[float, float]] | None = None) -> None:
        """SDO configuration of every device (raises DeviceConfigurationError with the reason)."""
        for dev in self.devices:
            dev.wait_present()
        for i, drive in enumerate(self.vsm_drives):
            drive.configure(None if vsm_position_limits is None else vsm_position_limits[drive.cfg.leg])
        for drive in self.load_drives:
            drive.configure(None if load_position_limits is None else load_position_limits[drive.cfg.leg])
        self.module.configure()

    def nmt(self, command: int, node_id: int = NMT_BROADCAST) -> None:
        self.network.send_message(0, bytes([command, node_id]))

    def start_nodes(self) -> None:
        for dev in self.devices:
            self.nmt(NMT_START, dev.node_id)

    def stop_nodes(self) -> None:
        for dev in self.devices:
            self.nmt(NMT_ENTER_PRE_OPERATIONAL, dev.node_id)

    def send_sync(self) -> None:
        self.network.bus.send(self._sync_msg)

    def send(self, cob_id: int, data: bytes) -> None:
        self.network.bus.send(Frame(arbitration_id=cob_id, is_extended_id=False, data=data))

    def receive_thread_alive(self) -> bool:
        notifier = self.network.notifier if self.network is not None else None
        return notifier is not None and notifier.exception is None and self.errors.receive_error is None

    def close(self) -> None:
        network, self.network = self.network, None
        if network is None:
            return
        try:
            network.disconnect()
        except Exception as exc:  # a dead bus must not prevent cleanup
            logger.warning("closing the bus: %s", exc)
