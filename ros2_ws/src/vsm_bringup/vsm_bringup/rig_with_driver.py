"""The simulated rig and the driver in one process, on python-can's in-process `virtual` bus.

    ros2 run vsm_bringup rig_with_driver [--model dynamic|quasistatic] [--sensor-noise] \\
        --ros-args --params-file $(ros2 pkg prefix vsm_bringup)/share/vsm_bringup/config/driver_sim.yaml

A composition, as ros2_control loads mock hardware beside an unchanged controller manager: the
driver node is vsm_control's own (`vsm_control.driver.node.main`, the code the rig runs), given
`interface:=virtual` and a channel of this process; vsm_sim's simulated CANopen devices sit at the
far end of that channel. Neither package knows the other is in the process. Without a bridge the
bus carries the 2 ms cycle of config/can_bus.yaml (the rig process's websocket bridge does not).
Everything after `--ros-args` goes to the driver node.
"""
from __future__ import annotations

import argparse
import os
import sys

import can

from vsm_control.canbus.config import load_bus_config
from vsm_control.driver import node as driver_node


def parse_args(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    ros_args: list[str] = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    ap = argparse.ArgumentParser(prog="rig_with_driver", description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="dynamic", choices=("quasistatic", "dynamic"),
                    help="simulated rig model (default dynamic: vsm_sim.physics)")
    ap.add_argument("--sensor-noise", action="store_true", help="the sensor models of vsm_sim's sim.yaml")
    ap.add_argument("--truth", default=None, metavar="PATH",
                    help="the simulated rig's true parameters and imperfections (vsm_sim truth file; default: ideal)")
    ap.add_argument("--channel", default=None,
                    help="virtual channel name (default: one of this process, vsm_rig_<pid>)")
    return ap.parse_args(argv), ros_args


def main(argv: list[str] | None = None) -> int:
    args, ros_args = parse_args(sys.argv[1:] if argv is None else argv)
    from vsm_sim.rig import make_sim_rig        # the far end of the wire
    from vsm_sim.truth import ideal_truth, load_truth

    channel = args.channel or f"vsm_rig_{os.getpid()}"
    cfg = load_bus_config().with_overrides(interface="virtual", channel=channel)
    truth = load_truth(args.truth) if args.truth else ideal_truth()
    rig = make_sim_rig(cfg, can.Bus(interface="virtual", channel=channel), args.model, truth, args.sensor_noise)
    rig.start()
    print(f"[rig_with_driver] simulated rig ({args.model}) on virtual:{channel}", file=sys.stderr, flush=True)
    try:
        # The bus parameters last: they win over a parameter file's interface/channel.
        return driver_node.main(["rig_with_driver", *(ros_args or ["--ros-args"]),
                                 "-p", "interface:=virtual", "-p", f"channel:={channel}"])
    finally:
        rig.stop()


if __name__ == "__main__":
    sys.exit(main())
