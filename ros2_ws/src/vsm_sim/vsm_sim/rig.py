"""The simulated rig as its own process (`vsm_sim rig`): the simulated CANopen devices plus a rig
model on a python-can interface, so that a test can kill it like a pulled cable.

    ros2 run vsm_sim rig --interface virtual --channel vsm_rig            # in-process bus only
    ros2 run vsm_sim rig --interface socketcan --channel vcan0            # kernel virtual CAN
    ros2 run vsm_sim rig --serve 127.0.0.1:54701                          # hosts a python-can-remote
        # websocket bridge; the driver connects with interface=remote channel=ws://127.0.0.1:54701/
    ros2 run vsm_sim rig --serve 127.0.0.1:54701 --ros                    # + ROS fault injection
        # (node vsm_sim_rig, service vsm_sim/inject_fault: the integration tests' backend)
    ros2 run vsm_sim rig --interface remote --channel ws://127.0.0.1:54701/   # joins an external bridge
        # (python -m can_remote -i virtual -c vsm_rig -H 127.0.0.1 -p 54701)

    ros2 run vsm_sim rig --model dynamic --truth truth.yaml               # a rig that is not the model

Prints one line `vsm_sim rig ready ...` on stdout once the devices have booted, then runs until
SIGINT/SIGTERM (clean power-off: heartbeats stop, bus closed). The model is the quasi-static rig
(default) or the dynamic one (`--model dynamic`, vsm_sim.physics); `--sensor-noise` adds the sensor
models of sim.yaml. `--truth PATH` builds the rig from a truth file (vsm_sim.truth: rig.yaml format
plus imperfections) instead of config/rig.yaml; without it the rig is the ideal one.
"""
from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading

import can

from vsm_control.canbus.config import load_bus_config
from vsm_control.config import ConfigError

from .devices import SimRig
from .truth import Truth, ideal_truth, load_truth

SERVED_CHANNEL = "vsm_rig_remote"
STATUS_PERIOD = 5.0     # [s] between the log lines on unanswered SYNCs


def build_model(name: str, params=None, truth: Truth | None = None):
    """The rig model `name` ('quasistatic' | 'dynamic') of `truth` (default: the ideal rig of
    config/rig.yaml, or of `params`)."""
    truth = truth if truth is not None else ideal_truth(params)
    if name == "dynamic":
        from .physics import DynamicRig
        return DynamicRig(params=truth.params, imperfections=truth.imperfections)
    if name == "quasistatic":
        from .quasistatic_rig import QuasiStaticRig
        return QuasiStaticRig(truth.params, imperfections=truth.imperfections)
    raise ValueError(f"unknown rig model {name!r} (quasistatic | dynamic)")


def make_sim_rig(cfg, bus, model: str, truth: Truth, sensor_noise: bool) -> SimRig:
    """The simulated devices on `bus` (python-can, configured by `cfg`) fed by rig model `model`
    of `truth`, with sim.yaml's sensor models when `sensor_noise` (not started)."""
    sensors = None
    if sensor_noise:
        from .sensors import RigSensors
        sensors = RigSensors.from_file()
    return SimRig(cfg, build_model(model, truth=truth), bus=bus, sensors=sensors, imperfections=truth.imperfections)


def start_remote_server(host: str, port: int, channel: str):
    """A python-can-remote websocket bridge in this process, serving the virtual channel `channel`."""
    from can_remote import RemoteServer

    server = RemoteServer(host=host, port=port, interface="virtual", channel=channel)
    thread = threading.Thread(target=server.serve_forever, name="can-remote-server", daemon=True)
    thread.start()
    return server


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="vsm_sim rig", description=__doc__.split("\n\n")[0])
    ap.add_argument("--interface", default=None, help="python-can interface (default: config/can_bus.yaml)")
    ap.add_argument("--channel", default=None, help="channel (default: config/can_bus.yaml)")
    ap.add_argument("--bitrate", type=int, default=None)
    ap.add_argument("--bus-config", default=None, help="bus YAML (default: config/can_bus.yaml)")
    ap.add_argument("--model", default="quasistatic", choices=("quasistatic", "dynamic"))
    ap.add_argument("--sensor-noise", action="store_true", help="sensor models of sim.yaml")
    ap.add_argument("--truth", default=None, metavar="PATH",
                    help="the simulated rig's true parameters and imperfections (rig.yaml format + "
                         "imperfections; default: the ideal rig of config/rig.yaml)")
    ap.add_argument("--serve", default=None, metavar="HOST:PORT",
                    help="host a python-can-remote bridge (e.g. 127.0.0.1:54701) and join it in-process")
    ap.add_argument("--ros", action="store_true",
                    help="also start the ROS node vsm_sim_rig with the fault-injection service (tests)")
    ap.add_argument("--ignore-sigint", action="store_true",
                    help="keep running on SIGINT (stop on SIGTERM only), as rig hardware keeps its power when "
                         "a Ctrl-C stops a launch: the driver then disables the drives on a live bus")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        truth = load_truth(args.truth) if args.truth else ideal_truth()
        build_model(args.model, truth=truth)            # refuses a truth the model cannot simulate
    except (ConfigError, FileNotFoundError, ValueError) as exc:
        print(f"vsm_sim rig: {exc}", file=sys.stderr)
        return 2
    cfg = load_bus_config(args.bus_config)
    server = None
    if args.serve:
        host, _, port = args.serve.rpartition(":")
        server = start_remote_server(host or "127.0.0.1", int(port), SERVED_CHANNEL)
        cfg = cfg.with_overrides(interface="virtual", channel=SERVED_CHANNEL)
        where = f"remote ws://{host or '127.0.0.1'}:{int(port)}/"
    else:
        overrides = {k: v for k, v in (("interface", args.interface), ("channel", args.channel),
                                       ("bitrate", args.bitrate)) if v}
        cfg = cfg.with_overrides(**overrides) if overrides else cfg
        where = f"{cfg.interface} {cfg.channel}"
    rig = make_sim_rig(cfg, can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate),
                       args.model, truth, args.sensor_noise)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, signal.SIG_IGN if args.ignore_sigint else (lambda *_: stop.set()))
    rig.start()
    ros_node = None
    if args.ros:
        from .rig_ros import start_ros_side
        ros_node, _ = start_ros_side(rig)
    # Everything built so far lives as long as the process: keep it out of the collector's full
    # scans, which otherwise stop every thread (the devices answering SYNC) for tens of ms.
    gc.freeze()
    nodes = ",".join(str(d.node_id) for d in rig.devices)
    print(f"vsm_sim rig ready on {where} (nodes {nodes}, model {args.model}, "
          f"truth {truth.source or 'ideal'})", flush=True)
    try:
        dropped = 0
        while not stop.wait(STATUS_PERIOD):
            if rig.syncs_dropped > dropped:     # the host starved this process: say so in its log
                print(f"vsm_sim rig: {rig.syncs_dropped - dropped} SYNC(s) in the last {STATUS_PERIOD:.0f} s "
                      f"waited > {rig.stale_sync_age(rig.sync_period()) * 1e3:.0f} ms and were not answered "
                      f"({rig.syncs_dropped} of {rig.sync_count} in all)", flush=True)
                dropped = rig.syncs_dropped
    finally:
        if ros_node is not None:
            from .rig_ros import stop_ros_side
            stop_ros_side(ros_node)
        rig.stop()
        if server is not None:
            server.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
