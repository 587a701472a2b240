"""A second command source in its own process (`python -m support.command_source ...`), for the
command-authority tests: it claims the resources given (retrying every --retry seconds until
granted, each answer printed as `claim: success=<bool> <message>`), publishes ActuatorCommand
`--lengths` (and, with --load-force, LoadCommand MODE_LEG_FORCE) at --rate with header.frame_id =
--client-id whether it holds the authority or not, and releases on SIGINT (`released: ...`)."""
from __future__ import annotations

import argparse
import signal
import time

import rclpy
from rclpy.signals import SignalHandlerOptions

from vsm_control import topics
from vsm_interfaces.msg import ActuatorCommand, LoadCommand
from vsm_interfaces.srv import CommandAuthority


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--client-id", required=True)
    ap.add_argument("--resources", type=int, default=CommandAuthority.Request.RESOURCE_ALL)
    ap.add_argument("--lengths", type=float, nargs=3, required=True)
    ap.add_argument("--load-force", type=float, nargs=2)
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--retry", type=float, default=0.3)
    args = ap.parse_args()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    node = rclpy.create_node("command_source")
    cmd_pub = node.create_publisher(ActuatorCommand, topics.ACTUATOR_COMMAND, topics.COMMAND_QOS)
    load_pub = node.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
    client = node.create_client(CommandAuthority, topics.COMMAND_AUTHORITY)
    state = {"granted": False, "future": None, "last": -1e9}

    def request(action):
        return CommandAuthority.Request(client_id=args.client_id, action=action, resources=args.resources)

    print("ready", flush=True)
    next_tick = time.monotonic()
    while not stop:
        now = time.monotonic()
        future = state["future"]
        if future is not None and future.done():
            answer = future.result()
            print(f"claim: success={answer.success} {answer.message}", flush=True)
            state["granted"], state["future"] = answer.success, None
        if not state["granted"] and state["future"] is None and now - state["last"] >= args.retry \
                and client.service_is_ready():
            state["future"], state["last"] = client.call_async(request(CommandAuthority.Request.ACTION_CLAIM)), now
        if now >= next_tick:
            next_tick += 1.0 / args.rate
            stamp = node.get_clock().now().to_msg()
            msg = ActuatorCommand(actuator_lengths=list(args.lengths))
            msg.header.stamp, msg.header.frame_id = stamp, args.client_id
            cmd_pub.publish(msg)
            if args.load_force is not None:
                load = LoadCommand(mode=LoadCommand.MODE_LEG_FORCE, leg_targets=list(args.load_force))
                load.header.stamp, load.header.frame_id = stamp, args.client_id
                load_pub.publish(load)
        rclpy.spin_once(node, timeout_sec=max(0.0, min(0.01, next_tick - time.monotonic())))
    future = client.call_async(request(CommandAuthority.Request.ACTION_RELEASE))
    deadline = time.monotonic() + 5.0
    while not future.done() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if future.done():
        print(f"released: success={future.result().success} {future.result().message}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
