"""The demo's MCAP recorder writes bags that a ROS 2 MCAP reader decodes (the ros2msg schema text
with nested definitions, CDR payloads as they came over DDS), as `ros2 bag` / Foxglove read them."""
import math

import rclpy
from mcap_ros2.reader import read_ros2_messages
from rclpy.node import Node

from support.ros_process import wait_for
from vsm_bringup.demo.recorder import McapRecorder, message_definition
from vsm_interfaces.msg import DriveState, RigState


def test_message_definition_carries_nested_types():
    text = message_definition("vsm_interfaces/msg/RigState")
    assert "MSG: vsm_interfaces/DriveState" in text and "MSG: std_msgs/Header" in text
    assert "MSG: builtin_interfaces/Time" in text


def test_recorded_bag_decodes(tmp_path):
    rclpy.init()
    node = Node("recorder_test")
    try:
        path = tmp_path / "rig.mcap"
        recorder = McapRecorder(node, path, {"/vsm/rig_state": RigState})
        pub = node.create_publisher(RigState, "/vsm/rig_state", 10)
        sent = []
        for k in range(5):
            msg = RigState(pitch=0.01 * k, roll=-0.02 * k, cycle_counter=k, fault_reason=f"r{k}",
                           drives=[DriveState(name="vsm_leg_1", node_id=1, position=0.3 + k * 1e-3)])
            sent.append(msg)

        spin = lambda: rclpy.spin_once(node, timeout_sec=0.05)  # noqa: E731
        wait_for(lambda: pub.get_subscription_count() >= 1, 20.0, spin, "the recorder's subscription")
        for msg in sent:
            pub.publish(msg)
        wait_for(lambda: recorder.counts["/vsm/rig_state"] >= len(sent), 20.0, spin, "recorded messages")
        recorder.close()
        decoded = [m.ros_msg for m in read_ros2_messages(str(path))]
        assert len(decoded) == len(sent)
        by_counter = {m.cycle_counter: m for m in decoded}
        for msg in sent:
            got = by_counter[msg.cycle_counter]
            assert math.isclose(got.pitch, msg.pitch) and math.isclose(got.roll, msg.roll)
            assert got.fault_reason == msg.fault_reason
            assert got.drives[0].name == "vsm_leg_1" and math.isclose(got.drives[0].position, msg.drives[0].position)
    finally:
        node.destroy_node()
        rclpy.shutdown()
