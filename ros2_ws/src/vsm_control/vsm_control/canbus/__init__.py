"""The rig's CANopen bus: configuration (config/can_bus.yaml + EDS), bus load, PDO encoding,
SI <-> device scaling, CiA 402 state stepping and the driver-side device wrappers.
The one owner of the CAN protocol; used by the driver and by vsm_sim's simulated devices."""
from .busload import BusLoad, BusOverloadError, check_bus_load, compute_bus_load, frame_bits
from .config import BusConfig, BusConfigError, DeviceConfig, load_bus_config

__all__ = ["BusConfig", "BusConfigError", "BusLoad", "BusOverloadError", "DeviceConfig",
           "check_bus_load", "compute_bus_load", "frame_bits", "load_bus_config"]
