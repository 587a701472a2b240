"""Fill any ROS 2 message with deterministic, non-default values (for round-trip tests)."""
from __future__ import annotations

import importlib
import inspect
import math
import re

_ARRAY = re.compile(r"^(?P<base>.+?)\[(?P<n>\d*)\]$")
_SEQUENCE = re.compile(r"^sequence<(?P<base>[^,>]+)(?:, (?P<n>\d+))?>$")


def message_types(module_name: str) -> list[type]:
    """All message classes of e.g. 'vsm_interfaces.msg'."""
    module = importlib.import_module(module_name)
    return [cls for _, cls in inspect.getmembers(module, inspect.isclass)
            if hasattr(cls, "get_fields_and_field_types")]


def _scalar(base: str, seed: int):
    if base == "boolean":
        return seed % 2 == 1
    if base in ("float", "double"):
        return seed * 0.25 + 0.125 if base == "float" else seed * 1.0e-3 + math.pi / 7
    if base.startswith("uint") or base in ("octet", "byte", "char"):
        return (seed * 7 + 3) % 200
    if base.startswith("int"):
        return -((seed * 5 + 1) % 100)
    if base in ("string", "wstring") or base.startswith("string<"):
        return f"value-{seed}"
    raise KeyError(base)


def _value(type_name: str, seed: int):
    match = _ARRAY.match(type_name)
    if match:
        count = int(match["n"]) if match["n"] else 2
        return [_value(match["base"], seed + k) for k in range(count)]
    match = _SEQUENCE.match(type_name)
    if match:
        return [_value(match["base"], seed + k) for k in range(2)]
    try:
        return _scalar(type_name, seed)
    except KeyError:
        package, name = type_name.split("/")
        cls = getattr(importlib.import_module(f"{package}.msg"), name)
        return filled(cls, seed)


def filled(cls: type, seed: int = 1):
    """An instance of message class `cls` with every field set, nested messages included."""
    message = cls()
    for index, (field, type_name) in enumerate(cls.get_fields_and_field_types().items()):
        value = _value(type_name, seed + 11 * index)
        if type_name in ("builtin_interfaces/Time", "builtin_interfaces/Duration"):
            value.nanosec = value.nanosec % 1_000_000_000
        setattr(message, field, value)
    return message
