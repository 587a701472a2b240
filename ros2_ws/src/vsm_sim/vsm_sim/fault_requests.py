"""Validation of fault-injection requests (vsm_interfaces/InjectFault, the `vsm_sim rig --ros`
service) against the running rig, before anything is injected. ROS-free.

Every field is checked for its fault kind (see InjectFault.srv):
  fault       one of FAULT_KINDS;
  target      the kind's target: a measuring-module channel name, a drive name, a node id of the
              rig (decimal), a handle of an earlier answer (clear; empty = all), or empty;
  value       finite always; noise std in (0, full scale of the channel], EMCY code 0 (default) or
              0x1000..0xFFFF (an integer), error-frame count an integer in [0, max_error_frames];
              0 for kinds that take no value;
  persistent  only for drive_fault.
A bad request raises FaultRequestError naming the field; the service answers success=False with it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Collection

from vsm_control.canbus.scaling import INT16_RANGE
from vsm_control.config import integer, require

from .sim_config import load_sim_config

EMCY_CODE_RANGE = (0x1000, 0xFFFF)     # CiA 301 EMCY error codes (0x00xx: "no error / error reset")

# fault kind -> (what the target is, what the value is)
FAULT_KINDS: dict[str, tuple[str | None, str | None]] = {
    "stick_sensor": ("channel", None),
    "noisy_sensor": ("channel", "noise_std"),
    "drive_fault": ("drive", "emcy_code"),
    "heartbeat_loss": ("node", None),
    "silence_node": ("node", None),
    "error_frames": (None, "count"),
    "bus_off": (None, None),
    "cable_pulled": (None, None),
    "clear": ("handle", None),
}


class FaultRequestError(ValueError):
    """An InjectFault request is invalid; the message names the field."""


@dataclass(frozen=True)
class FaultRequest:
    """A validated request: `target` parsed (str channel/drive, int node id/handle, None)."""

    fault: str
    target: str | int | None
    value: float | int
    persistent: bool


def _integer(value: float, what: str) -> int:
    if not float(value).is_integer():
        raise FaultRequestError(f"value: {what} must be an integer, got {value!r}")
    return int(value)


def _decimal(text: str, what: str) -> int:
    if not (text.isascii() and text.isdigit()):
        raise FaultRequestError(f"target: {what} must be a decimal number, got {text!r}")
    return int(text)


def validate_request(fault: str, target: str, value: float, persistent: bool, *, channels: dict[str, float],
                     drives: Collection[str], node_ids: Collection[int], handles: Collection[int],
                     max_error_frames: int) -> FaultRequest:
    """The request parsed and checked against the rig: `channels` {name: full scale in SI units},
    `drives` names, `node_ids` of the rig's devices, `handles` of injected faults."""
    if fault not in FAULT_KINDS:
        raise FaultRequestError(f"fault: unknown fault {fault!r} (one of {sorted(FAULT_KINDS)})")
    target_kind, value_kind = FAULT_KINDS[fault]
    value = float(value)
    if not math.isfinite(value):
        raise FaultRequestError(f"value: must be finite, got {value!r}")
    if persistent and fault != "drive_fault":
        raise FaultRequestError(f"persistent: applies to drive_fault only, not {fault}")
    parsed_target: str | int | None = None
    if target_kind is None:
        if target:
            raise FaultRequestError(f"target: {fault} takes no target, got {target!r}")
    elif target_kind == "channel":
        if target not in channels:
            raise FaultRequestError(f"target: unknown sensor channel {target!r} (one of {sorted(channels)})")
        parsed_target = target
    elif target_kind == "drive":
        if target not in drives:
            raise FaultRequestError(f"target: unknown drive {target!r} (one of {sorted(drives)})")
        parsed_target = target
    elif target_kind == "node":
        node = _decimal(target, "node id")
        if node not in node_ids:
            raise FaultRequestError(f"target: unknown node id {node} (the rig has {sorted(node_ids)})")
        parsed_target = node
    elif target:                                      # handle; empty = clear everything
        handle = _decimal(target, "handle")
        if handle not in handles:
            raise FaultRequestError(f"target: no injected fault with handle {handle}")
        parsed_target = handle
    parsed_value: float | int = 0
    if value_kind is None:
        if value != 0.0:
            raise FaultRequestError(f"value: {fault} takes no value, got {value!r}")
    elif value_kind == "noise_std":
        full_scale = channels[parsed_target]
        if not 0.0 < value <= full_scale:
            raise FaultRequestError(f"value: noise std must be in (0, {full_scale:g}] (the channel's full scale), "
                                    f"got {value!r}")
        parsed_value = value
    elif value_kind == "emcy_code":
        code = _integer(value, "EMCY code")
        if code != 0 and not EMCY_CODE_RANGE[0] <= code <= EMCY_CODE_RANGE[1]:
            raise FaultRequestError(f"value: EMCY code must be 0 (default) or 0x{EMCY_CODE_RANGE[0]:04X}.."
                                    f"0x{EMCY_CODE_RANGE[1]:04X}, got {value!r}")
        parsed_value = code
    else:
        count = _integer(value, "error-frame count")
        if not 0 <= count <= max_error_frames:
            raise FaultRequestError(f"value: error-frame count must be in [0, {max_error_frames}], got {count}")
        parsed_value = count
    return FaultRequest(fault=fault, target=parsed_target, value=parsed_value, persistent=bool(persistent))


def channel_full_scales(module) -> dict[str, float]:
    """{channel name: full scale [SI]} of a SimMeasuringModule (int16 counts times the channel's unit)."""
    return {ch.name: INT16_RANGE[1] * 10.0 ** -module.decimal_digits[sub] for sub, ch in module.channels.items()}


def max_error_frames(sim_config: dict | None = None) -> int:
    """Largest error-frame count one request may inject (sim.yaml fault_injection.max_error_frames)."""
    cfg = load_sim_config() if sim_config is None else sim_config
    section = require(cfg, "fault_injection", "")
    return integer(require(section, "max_error_frames", "fault_injection"), "fault_injection.max_error_frames", lo=0)
