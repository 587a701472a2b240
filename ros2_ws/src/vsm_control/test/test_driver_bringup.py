"""bring_up without devices on the bus (python-can's virtual bus, nobody else on the channel): the
configure stage fails with the reason and leaves nothing open behind it. The bring-up against a
simulated rig is exercised by every test of tests/driver (its harness is bring_up/bring_down)."""
from __future__ import annotations

import dataclasses
import os

import can.interfaces.virtual as virtual
import pytest

from vsm_control.canbus.busload import BusOverloadError
from vsm_control.canbus.config import load_bus_config
from vsm_control.canbus.devices import DeviceConfigurationError
from vsm_control.canbus.errors import CanBusError
from vsm_control.driver.bringup import bring_up
from vsm_control.driver.safety import load_safety_limits


def test_no_devices_fails_configure_with_the_reason_and_closes_the_bus():
    channel = f"vsm-bringup-empty-{os.getpid()}"
    cfg = dataclasses.replace(load_bus_config(), interface="virtual", channel=channel, first_heartbeat_timeout=0.2)
    with pytest.raises(DeviceConfigurationError, match=r"vsm_leg_1 \(node 1\): no heartbeat within 0.2 s"):
        bring_up(cfg, load_safety_limits())
    assert not virtual.channels.get(channel)            # the driver's bus left the channel


def test_an_overloaded_configuration_is_refused_before_the_bus_is_touched():
    channel = f"vsm-bringup-overload-{os.getpid()}"
    cfg = load_bus_config().with_overrides(interface="virtual", channel=channel, bitrate=500_000)
    with pytest.raises(BusOverloadError, match="bus overloaded, configuration refused") as info:
        bring_up(cfg, load_safety_limits())
    assert isinstance(info.value, CanBusError)
    assert channel not in virtual.channels
