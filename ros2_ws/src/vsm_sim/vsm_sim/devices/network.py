"""The simulated CAN network: a canopen Network whose transmissions pass a fault-injection hook and
whose periodic messages (every simulated heartbeat) come from one shared thread."""
from __future__ import annotations

import logging
import threading
import time
from typing import Callable

import can
import canopen

from vsm_control.canbus.network import NOTIFIER_POLL, Frame

logger = logging.getLogger(__name__)

HEARTBEAT_THREAD_TICK = 0.02        # [s] the heartbeat thread also runs the SYNC watchdog this often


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


