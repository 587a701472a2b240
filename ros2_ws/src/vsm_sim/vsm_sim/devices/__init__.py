"""Simulated CANopen devices of the VSM rig, on canopen LocalNodes built from the same EDS files.

  network.SimNetwork               the bus side: fault-injection hooks, one heartbeat thread
  device.SimDevice                 what every device shares: LocalNode, NMT gating, PDOs from the OD
  drive.SimDrive                   CiA 402 drive: state machine, CSP/CST, software limits, fault with
                                   EMCY, its own position frame (encoder offset until homed)
  measuring_module.SimMeasuringModule  CiA 404-style analogue inputs (5 leg forces, 2 angles)
  sim_rig.SimRig                   the devices plus a rig model (vsm_sim.rig_interface.RigModel) on one bus

`from vsm_sim.devices import SimRig` (and the other classes) is the package's API.
"""
from .device import SimDevice
from .drive import SimDrive
from .measuring_module import SimMeasuringModule
from .network import HeartbeatProducer, HeartbeatTask, SimNetwork
from .sim_rig import SimRig

__all__ = ["HeartbeatProducer", "HeartbeatTask", "SimDevice", "SimDrive", "SimMeasuringModule", "SimNetwork",
           "SimRig"]
