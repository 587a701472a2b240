"""The common base of every error the CAN protocol layer raises (vsm_control.canbus).

Callers (the driver node, the bring-up) catch `CanBusError` for anything the bus configuration,
the bus-load check, the devices or the scaling refuse; the python-can interface's own errors
(`can.CanError`) and the operating system's (`OSError`) are separate and caught by name.
"""
from __future__ import annotations


class CanBusError(Exception):
    """Base of BusConfigError, BusOverloadError, DeviceConfigurationError, PdoLayoutError and ScalingError."""
