"""Every exception the CAN protocol layer defines is a CanBusError (and keeps its builtin base),
so that callers catch one type for the bus and python-can's / the OS's own errors by name."""
from __future__ import annotations

import importlib
import pkgutil

import pytest

import vsm_control.canbus as canbus
from vsm_control.canbus.busload import BusOverloadError
from vsm_control.canbus.config import BusConfigError
from vsm_control.canbus.devices import DeviceConfigurationError
from vsm_control.canbus.errors import CanBusError
from vsm_control.canbus.pdo import PdoLayoutError
from vsm_control.canbus.scaling import ScalingError, to_counts


def _exceptions_defined_in_canbus() -> list[type]:
    found = []
    for info in pkgutil.iter_modules(canbus.__path__):
        module = importlib.import_module(f"vsm_control.canbus.{info.name}")
        found += [obj for obj in vars(module).values()
                  if isinstance(obj, type) and issubclass(obj, BaseException) and obj.__module__ == module.__name__]
    return found


def test_every_canbus_exception_is_a_canbuserror():
    found = _exceptions_defined_in_canbus()
    assert {BusConfigError, BusOverloadError, DeviceConfigurationError, PdoLayoutError, ScalingError} <= set(found)
    assert [e.__name__ for e in found if not issubclass(e, CanBusError)] == []


@pytest.mark.parametrize("error, base", [(BusConfigError, ValueError), (BusOverloadError, RuntimeError),
                                         (DeviceConfigurationError, RuntimeError), (PdoLayoutError, ValueError),
                                         (ScalingError, ValueError)])
def test_the_builtin_bases_are_kept(error, base):
    assert issubclass(error, base)


def test_a_raised_scaling_error_is_caught_as_canbuserror():
    with pytest.raises(CanBusError, match="outside"):
        to_counts(1.0, 1e-6, (-10, 10))
