"""CiA 404-style analogue input module of the rig (5 leg forces, 2 angles), sampled on SYNC."""
from __future__ import annotations

from typing import Callable

from vsm_control.canbus.config import DeviceConfig
from vsm_control.canbus.scaling import sensor_counts_saturated

from .device import SimDevice
from .network import SimNetwork

AI_STATUS_OVERRANGE = 0x02          # CiA 404 0x6150 bit 1: positive/negative overload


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

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == self.AI_DECIMAL_DIGITS_PV and subindex in self.decimal_digits:
            self.decimal_digits[subindex] = od.decode_raw(data)


