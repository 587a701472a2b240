"""The fault-injection service of `vsm_sim rig --ros` refuses every invalid InjectFault request with
success=False and the reason, over the real service (the rig as its own process, ROS over DDS), and
the rig keeps answering SYNC on the bus (python-can-remote bridge on 127.0.0.1) afterwards.

Each refusal is one request against the same rig process; the last tests check that nothing was
injected by them (every device's TPDO on SYNC, no drive in FAULT) and that valid requests still work.
"""
from __future__ import annotations

import math
import socket
import struct
import subprocess
import sys
import time

import can
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor

from vsm_control.canbus import cia402
from vsm_control.canbus.config import load_bus_config
from vsm_interfaces.srv import InjectFault

READY_TIMEOUT = 60.0       # [s] process start, device boot, ROS node
CALL_TIMEOUT = 20.0        # [s] service discovery (DDS) and answer
FRAME_TIMEOUT = 5.0        # [s]
NAN = float("nan")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class RigService:
    """The rig process, a ROS client of its service, and a CAN client on its bridge."""

    def __init__(self, log_path):
        self.port = _free_port()
        self.log = open(log_path, "w")
        self.proc = subprocess.Popen([sys.executable, "-m", "vsm_sim.rig", "--serve", f"127.0.0.1:{self.port}",
                                      "--ros"], stdout=subprocess.PIPE, stderr=self.log, text=True)
        line = self.proc.stdout.readline()
        assert line.startswith("vsm_sim rig ready"), f"{line!r}; log {log_path}"
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("vsm_sim_fault_service_test", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.client = self.node.create_client(InjectFault, "vsm_sim/inject_fault")
        deadline = time.monotonic() + READY_TIMEOUT
        while not self.client.service_is_ready():
            assert time.monotonic() < deadline, "InjectFault service not found"
            self.executor.spin_once(timeout_sec=0.1)
        self.bus = can.Bus(interface="remote", channel=f"ws://127.0.0.1:{self.port}/")
        self.cfg = load_bus_config()

    def call(self, fault: str, target: str = "", value: float = 0.0, persistent: bool = False):
        future = self.client.call_async(InjectFault.Request(fault=fault, target=target, value=float(value),
                                                            persistent=persistent))
        self.executor.spin_until_future_complete(future, timeout_sec=CALL_TIMEOUT)
        assert future.done(), f"no answer to {fault} {target} {value}"
        return future.result()

    def sync_frames(self) -> dict[int, bytes]:
        """NMT start all, one SYNC: the first frame of every TPDO COB-ID that answers it."""
        self.bus.send(can.Message(arbitration_id=0x000, data=[0x01, 0x00], is_extended_id=False))
        time.sleep(0.2)
        while self.bus.recv(timeout=0.0) is not None:
            pass
        self.bus.send(can.Message(arbitration_id=self.cfg.sync_cob_id, data=b"", is_extended_id=False))
        wanted = {0x181, 0x182, 0x183, 0x184, 0x185, 0x18A, 0x28A}
        seen: dict[int, bytes] = {}
        deadline = time.monotonic() + FRAME_TIMEOUT
        while set(seen) != wanted and time.monotonic() < deadline:
            msg = self.bus.recv(timeout=0.1)
            if msg is not None and msg.arbitration_id in wanted:
                seen.setdefault(msg.arbitration_id, bytes(msg.data))
        return seen

    def close(self) -> None:
        self.bus.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self.log.close()


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    service = RigService(tmp_path_factory.mktemp("fault_service") / "rig.log")
    try:
        yield service
    finally:
        service.close()


REFUSALS = [
    # (fault, target, value, persistent, what the reason says)
    ("melt_down", "", 0.0, False, "unknown fault"),
    ("", "", 0.0, False, "unknown fault"),
    ("noisy_sensor", "leg_force_1", NAN, False, "finite"),
    ("noisy_sensor", "leg_force_1", math.inf, False, "finite"),
    ("noisy_sensor", "leg_force_1", -1.0, False, "noise std"),
    ("noisy_sensor", "leg_force_1", 0.0, False, "noise std"),
    ("noisy_sensor", "leg_force_1", 1.0e6, False, "full scale"),
    ("noisy_sensor", "no_such_channel", 1.0, False, "unknown sensor channel"),
    ("stick_sensor", "", 0.0, False, "unknown sensor channel"),
    ("stick_sensor", "pitch_angle", 2.0, False, "takes no value"),
    ("drive_fault", "vsm_leg_9", 0.0, False, "unknown drive"),
    ("drive_fault", "vsm_leg_1", 1.0e30, False, "EMCY code"),
    ("drive_fault", "vsm_leg_1", -0x2310, False, "EMCY code"),
    ("drive_fault", "vsm_leg_1", 5.0, False, "EMCY code"),
    ("drive_fault", "vsm_leg_1", 0x2310 + 0.5, False, "integer"),
    ("drive_fault", "vsm_leg_1", NAN, True, "finite"),
    ("heartbeat_loss", "99", 0.0, False, "unknown node id"),
    ("heartbeat_loss", "-3", 0.0, False, "decimal"),
    ("silence_node", "abc", 0.0, False, "decimal"),
    ("silence_node", "", 0.0, False, "decimal"),
    ("silence_node", "10", 0.0, True, "persistent"),
    ("error_frames", "", -1.0, False, "count"),
    ("error_frames", "", 2.5, False, "integer"),
    ("error_frames", "", 1.0e9, False, "count"),
    ("error_frames", "", NAN, False, "finite"),
    ("error_frames", "3", 3.0, False, "takes no target"),
    ("bus_off", "", 1.0, False, "takes no value"),
    ("cable_pulled", "", 0.0, True, "persistent"),
    ("clear", "12345", 0.0, False, "no injected fault"),
    ("clear", "x", 0.0, False, "decimal"),
]


@pytest.mark.parametrize("fault,target,value,persistent,reason", REFUSALS,
                         ids=[f"{r[0] or 'empty'}-{r[1] or 'none'}-{r[2]}-{r[3]}" for r in REFUSALS])
def test_invalid_request_is_refused_with_the_reason(rig, fault, target, value, persistent, reason):
    answer = rig.call(fault, target, value, persistent)
    assert not answer.success, answer.message
    assert answer.message.startswith("refused: ") and reason in answer.message, answer.message
    assert rig.proc.poll() is None, "the rig process died"


def test_refused_requests_injected_nothing_and_the_rig_answers_sync(rig):
    """After every refusal: all 7 TPDOs answer a SYNC and no drive is in FAULT (statusword of each)."""
    frames = rig.sync_frames()
    assert set(frames) == {0x181, 0x182, 0x183, 0x184, 0x185, 0x18A, 0x28A}, sorted(hex(c) for c in frames)
    for cob in (0x181, 0x182, 0x183, 0x184, 0x185):
        statusword = struct.unpack_from("<H", frames[cob])[0]
        assert cia402.state_from_statusword(statusword) != cia402.FAULT, hex(cob)


def test_valid_requests_still_work_and_the_rig_keeps_answering(rig):
    """A noisy channel at 50 N std, 3 error frames, a stuck angle: accepted with handles; the SYNC is
    still answered with every TPDO; clear by handle, then clear all."""
    noisy = rig.call("noisy_sensor", "leg_force_1", 50.0)
    assert noisy.success and noisy.handle > 0, noisy.message
    frames = rig.call("error_frames", "", 3.0)
    assert frames.success, frames.message
    stuck = rig.call("stick_sensor", "pitch_angle")
    assert stuck.success and stuck.handle not in (0, noisy.handle), stuck.message
    assert len(rig.sync_frames()) == 7
    assert rig.call("clear", str(noisy.handle)).success
    assert not rig.call("clear", str(noisy.handle)).success       # gone: its handle is unknown now
    assert rig.call("clear").success
    assert len(rig.sync_frames()) == 7
    assert rig.proc.poll() is None
