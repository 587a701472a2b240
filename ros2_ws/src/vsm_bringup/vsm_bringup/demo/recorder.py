"""Record ROS 2 topics to an MCAP bag (rosbag2's format) without rosbag2.

Messages arrive serialised (rclpy `raw=True` subscriptions) and are written as they came over DDS
(CDR), with the `ros2msg` schema rosbag2 writes: the type's .msg text followed by the definitions of
every nested type. `ros2 bag`, Foxglove and PlotJuggler read such files; tests read them back with
mcap-ros2-support's decoder.
"""
from __future__ import annotations

import re
import threading
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from mcap.writer import CompressionType, Writer

_SEPARATOR = "=" * 80
_BUILTIN = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
            "uint32", "int64", "uint64", "string", "wstring"}


def _msg_file(type_name: str) -> Path:
    package, _, name = type_name.replace("/msg/", "/").partition("/")
    return Path(get_package_share_directory(package)) / "msg" / f"{name}.msg"


def _field_types(text: str, package: str) -> list[str]:
    """Nested message types named by the fields of one .msg text, as 'pkg/Type'."""
    found = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        # Constants are always of builtin types, so the field type alone decides.
        base = re.sub(r"\[.*\]$", "", line.split()[0])
        if base in _BUILTIN or re.match(r"^w?string<", base):
            continue
        if "/" not in base:
            base = "std_msgs/Header" if base == "Header" else f"{package}/{base}"
        found.append(base)
    return found


def message_definition(type_name: str) -> str:
    """rosbag2's `ros2msg` schema text of `type_name` ('pkg/msg/Type' or 'pkg/Type')."""
    main_type = type_name.replace("/msg/", "/")
    text = _msg_file(main_type).read_text()
    parts, seen = [text.rstrip("\n")], {main_type}
    queue = _field_types(text, main_type.split("/")[0])
    while queue:
        nested = queue.pop(0)
        if nested in seen:
            continue
        seen.add(nested)
        nested_text = _msg_file(nested).read_text()
        parts.append(f"{_SEPARATOR}\nMSG: {nested}\n{nested_text.rstrip(chr(10))}")
        queue.extend(_field_types(nested_text, nested.split("/")[0]))
    return "\n".join(parts) + "\n"


class McapRecorder:
    """Subscribes `topics` ({topic: message class}) on `node` and writes them to `path`; a bag
    channel is named by the topic's fully qualified name (relative names resolved in the node's
    namespace, as `ros2 bag record` names them)."""

    def __init__(self, node, path: Path, topics: dict, qos=10):
        self._lock = threading.Lock()
        self._file = open(path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="vsm_control recorder")
        self._channels = {}
        self.counts = {topic: 0 for topic in topics}
        self._subs = []
        for topic, cls in topics.items():
            module = cls.__module__.split(".")[0]
            type_name = f"{module}/msg/{cls.__name__}"
            schema = self._writer.register_schema(type_name, "ros2msg", message_definition(type_name).encode())
            self._channels[topic] = self._writer.register_channel(node.resolve_topic_name(topic), "cdr", schema)
            self._subs.append(node.create_subscription(
                cls, topic, lambda data, topic=topic: self._write(topic, data, node), qos, raw=True))
        self._closed = False

    def _write(self, topic: str, data: bytes, node) -> None:
        stamp = node.get_clock().now().nanoseconds
        with self._lock:
            if self._closed:
                return
            self._writer.add_message(self._channels[topic], log_time=stamp, data=data, publish_time=stamp)
            self.counts[topic] += 1

    def close(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.finish()
                self._file.close()
