"""Echo node for the interface round-trip test (runs in its own process).

For every vsm_interfaces message type T it subscribes /roundtrip/T and republishes the received
message unchanged on /roundtrip_echo/T; it serves /roundtrip/solve_inverse, answering with a
solution built from the request so the caller can check both directions.
"""
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy

from support.message_fill import message_types
from vsm_interfaces.srv import CommandAuthority, InjectFault, SetFixture, SolveInverse, Tare

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


class EchoNode(Node):
    def __init__(self):
        super().__init__("interface_echo")
        self._keep = []
        for cls in message_types("vsm_interfaces.msg"):
            pub = self.create_publisher(cls, f"/roundtrip_echo/{cls.__name__}", QOS)
            self._keep.append(self.create_subscription(
                cls, f"/roundtrip/{cls.__name__}", lambda msg, pub=pub: pub.publish(msg), QOS))
        self.create_service(SolveInverse, "/roundtrip/solve_inverse", self._solve)
        self.create_service(InjectFault, "/roundtrip/inject_fault", self._inject)
        self.create_service(Tare, "/roundtrip/tare", self._tare)
        self.create_service(SetFixture, "/roundtrip/set_fixture", self._fixture)
        self.create_service(CommandAuthority, "/roundtrip/command_authority", self._authority)
        print("echo node ready", flush=True)

    def _inject(self, request, response):
        response.success = True
        response.message = f"{request.fault}|{request.target}|{request.value}|{request.persistent}"
        response.handle = int(request.value)
        return response

    def _tare(self, request, response):
        response.success = request.forces and request.angles
        response.samples = request.samples
        response.force_offsets = [request.samples + 0.5 * i for i in range(5)]
        response.force_std = [0.1 * i for i in range(5)]
        response.angle_offsets = [-1e-3 * request.samples, 2e-3]
        response.angle_std = [1e-4, 2e-4]
        response.message = "echo"
        return response

    def _authority(self, request, response):
        response.success = True
        response.message = f"{request.client_id}|{request.action}|{request.resources}"
        response.actuators_holder = response.load_unit_holder = request.client_id
        return response

    def _fixture(self, request, response):
        response.success = True
        response.message = f"{request.vent_springs}|{request.detach_load_unit}|{request.pin_ankle}"
        return response

    def _solve(self, request, response):
        response.success = True
        sol = response.solution
        sol.setpoint.pitch = request.pitch
        sol.setpoint.roll = request.roll
        sol.setpoint.pitch_stiffness = request.pitch_stiffness
        sol.setpoint.roll_stiffness = request.roll_stiffness
        sol.setpoint.objective = request.objective
        sol.external_torque = list(request.external_torque)
        sol.status_text = "echo"
        return response


def main():
    rclpy.init(args=sys.argv)
    node = EchoNode()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
