"""The main job: the gait stance phase on the simulated rig, end to end (README command 1).

Starts the simulated rig, the driver and the controller as separate processes (the rig behind a
python-can-remote bridge on loopback, as in the integration tests), configures and activates the
driver through its lifecycle, then replays the stance phase of config/gait_stance.yaml once per
phase (predefined stiffness, then energy-optimal): the control unit applies the gait torque profile,
scaled to what the rig's limits admit (vsm_control.model.gait.rig_torque_scale, with margin; the
driver's limits stay as configured), and the controller tracks the ankle angle, the setpoint
carrying the same torque as feed-forward. Stiffness targets the rig file's springs cannot reach at
every stance pose (a calibrated rig with dead volume is softer than the thesis's) are lowered into
reach first, and said so (vsm_control.calibration.evaluation.gait_plan). With --truth each sample
also carries the truth's stiffness at the measured configuration (demo.truth_eval), and the summary
its error against the controller's commanded K.
Telemetry goes to an MCAP bag and a CSV; the report has PNG plots and a printed summary table.

Why the rig is its own process by default: there the dynamic rig model has an interpreter (and a
core) of its own. Inside the driver's process (`--rig in-driver`, in-process virtual bus, 2 ms
cycle) the model's physics step, the simulated devices and the driver share one interpreter lock;
on this 2-core VM, with the controller and this process running too, a busy host then starves
the simulated devices for 50-200 ms now and then, and the driver faults (feedback or heartbeat
lost), as it should for a real device that went silent. On the bridge the driver runs a 10 ms cycle
(BRIDGE_CYCLE_PERIOD says why).
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

from vsm_control import topics
from vsm_control.authority_client import claim as claim_authority
from vsm_bringup.demo import report
from vsm_bringup.demo.recorder import McapRecorder
from vsm_bringup.system import (LifecycleClient, NodeSpinner, controller_process, free_port, rig_with_driver_process,
                                     remote_rig_driver_process, rig_process, start_processes, wait_until)
from vsm_control.calibration.evaluation import gait_plan
from vsm_control.model import gait, stiffness
from vsm_control.config import config_path, load_yaml
from vsm_control.model.params import load_params
from vsm_interfaces.msg import ActuatorCommand, ControllerState, LoadCommand, RigState, StiffnessSetpoint
from vsm_interfaces.srv import CommandAuthority

PHASE_OBJECTIVES = {"predefined_stiffness": StiffnessSetpoint.OBJECTIVE_WEIGHTED_FIT,
                    "energy_optimal": StiffnessSetpoint.OBJECTIVE_MIN_ENERGY}


class DemoError(RuntimeError):
    """The demo cannot go on (a failed transition, a rig fault); the message is the reason."""


class Progress:
    """A one-line progress bar on stderr (tqdm when available)."""

    def __init__(self, total: float, label: str):
        try:
            from tqdm import tqdm
            self._bar = tqdm(total=round(total, 2), desc=label, unit="s", file=sys.stderr,
                             bar_format="{desc:28s} {percentage:3.0f}%|{bar:30}| {n:.1f}/{total:.1f} s")
        except ImportError:
            self._bar = None
        self._done = 0.0

    def update(self, done: float) -> None:
        if self._bar is not None:
            self._bar.update(round(done - self._done, 2))
        self._done = done

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class DemoNode(Node):
    def __init__(self):
        super().__init__("vsm_gait_demo")
        self.setpoint_pub = self.create_publisher(StiffnessSetpoint, topics.STIFFNESS_SETPOINT, topics.COMMAND_QOS)
        self.load_pub = self.create_publisher(LoadCommand, topics.LOAD_COMMAND, topics.COMMAND_QOS)
        self.rig_state: RigState | None = None
        self.controller_state: ControllerState | None = None
        self.command: ActuatorCommand | None = None
        self._spinner = NodeSpinner(self)
        self.create_subscription(RigState, topics.RIG_STATE,
                                 lambda m: setattr(self, "rig_state", m), topics.MONITOR_QOS)
        self.create_subscription(ControllerState, topics.CONTROLLER_STATE,
                                 lambda m: setattr(self, "controller_state", m), topics.MONITOR_QOS)
        self.create_subscription(ActuatorCommand, topics.ACTUATOR_COMMAND,
                                 lambda m: setattr(self, "command", m), topics.MONITOR_QOS)

    def spin(self, timeout: float = 0.005) -> None:
        self._spinner(timeout)

    def publish(self, pitch: float, torque: float, phase: str, stiffness_targets) -> None:
        sp = StiffnessSetpoint()
        sp.header.stamp = self.get_clock().now().to_msg()
        sp.pitch, sp.roll = float(pitch), 0.0
        sp.pitch_stiffness, sp.roll_stiffness = stiffness_targets
        sp.feedforward_torque = [float(torque), 0.0]
        sp.mode = StiffnessSetpoint.MODE_COMPLIANT
        sp.objective = PHASE_OBJECTIVES[phase]
        self.setpoint_pub.publish(sp)
        load = LoadCommand()
        load.header.stamp = sp.header.stamp
        load.header.frame_id = self.get_fully_qualified_name()    # the load unit's command authority
        load.mode = LoadCommand.MODE_TORQUE
        load.torque = [-float(torque), 0.0]  # the control unit applies -f so the legs carry f
        self.load_pub.publish(load)

    def release_load(self) -> None:
        load = LoadCommand()
        load.header.stamp = self.get_clock().now().to_msg()
        load.header.frame_id = self.get_fully_qualified_name()
        load.mode = LoadCommand.MODE_OFF
        self.load_pub.publish(load)


def sample_row(params, node: DemoNode, t: float, phase: str, pct: float, pitch: float, torque: float, targets,
               truth=None) -> dict:
    """One CSV row; `truth` (demo.truth_eval.TruthStiffness, with --truth) adds the true K at the
    measured configuration."""
    rs, cs, cmd = node.rig_state, node.controller_state, node.command
    row = {"time": t, "phase": phase, "stance_percent": pct, "setpoint_pitch": pitch, "setpoint_roll": 0.0,
           "load_torque_pitch": torque, "load_torque_roll": 0.0,
           "target_pitch_stiffness": targets[0], "target_roll_stiffness": targets[1]}
    if rs is not None:
        row.update(measured_pitch=rs.pitch, measured_roll=rs.roll, rig_enabled=int(rs.enabled))
        for i in range(3):
            row[f"measured_q_a_{i + 1}"] = rs.actuator_positions[i]
            row[f"measured_leg_force_{i + 1}"] = rs.leg_forces[i]
            row[f"measured_q_f_{i + 1}"] = rs.spring_deflections[i]
            row[f"measured_v_a_{i + 1}"] = rs.actuator_velocities[i]
        try:
            k = stiffness.stiffness_from_leg_forces(params, (rs.pitch, rs.roll), rs.leg_forces).matrix
            row["measured_k_pitch"], row["measured_k_roll"] = k[0, 0], k[1, 1]
        except ValueError:
            pass
        if truth is not None:
            row.update(truth.row(rs))
    if cs is not None:
        row["controller_status"] = cs.status
        for i in range(3):
            row[f"solution_q_a_{i + 1}"] = cs.actuator_lengths[i]
            row[f"solution_leg_force_{i + 1}"] = cs.leg_forces[i]
            row[f"solution_q_f_{i + 1}"] = cs.spring_deflections[i]
        row["solution_k_pitch"], row["solution_k_offdiag"], row["solution_k_roll"] = (
            cs.stiffness_matrix[0], cs.stiffness_matrix[1], cs.stiffness_matrix[3])
    if cmd is not None:
        for i in range(3):
            row[f"commanded_q_a_{i + 1}"] = cmd.actuator_lengths[i]
    return row


def demo_plan(params, profile, phases, margin: float):
    """The gait load scale and the phases' stiffness targets for this rig file
    (vsm_control.calibration.evaluation.gait_plan): targets the rig model cannot reach at every stance
    pose are lowered into reach, then the rig's admissible scale (times `margin`) is lowered until
    every phase has a solution at every stance point within the limits the controller plans with
    (its limit_margin), so the controller never has to hold a command while the load keeps growing."""
    ros_params = load_yaml(config_path("controller.yaml", package="vsm_bringup"))["/**"]["ros__parameters"]
    try:
        return gait_plan(params, profile, phases, margin, limit_margin=float(ros_params.get("limit_margin", 1.0)))
    except ValueError as exc:
        raise DemoError(str(exc)) from None


def run(args) -> int:
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    params = load_params(args.params)
    profile = gait.load_stance_profile()
    plan = demo_plan(params, profile, args.phases, args.margin)
    scale = plan.scale
    truth = None
    if args.truth is not None:
        from vsm_bringup.demo.truth_eval import TruthStiffness
        truth = TruthStiffness(args.truth, params)
    pct_grid, pitch_grid, torque_grid = profile.sample(201)
    torque_grid = torque_grid * profile.body_mass * scale
    modes = profile.study["modes"]
    for phase in args.phases:
        wanted = {k: float(modes[phase][k]) for k in ("pitch_stiffness", "roll_stiffness") if k in modes[phase]}
        if plan.targets[phase] != wanted:
            print(f"[demo] {phase}: stiffness targets {wanted} Nm/rad are out of this rig's reach; running "
                  f"{ {k: round(v, 1) for k, v in plan.targets[phase].items()} } Nm/rad", file=sys.stderr)
    print(f"[demo] gait load scale {scale:.4f} (peak {np.max(np.abs(torque_grid)):.2f} Nm of "
          f"{np.max(np.abs(profile.sample(201)[2])) * profile.body_mass:.1f} Nm for {profile.body_mass:.0f} kg)",
          file=sys.stderr)

    logs = out / "logs"
    controller_args = ["-p", f"force_loop:={'true' if args.force_loop else 'false'}"]
    if args.rig == "process":
        port = free_port()
        processes = [rig_process(logs, port, truth=args.truth),
                     remote_rig_driver_process(logs, port, rig_params=args.params),
                     controller_process(logs, rig_params=args.params, extra=controller_args)]
    else:
        processes = [rig_with_driver_process(logs, truth=args.truth, rig_params=args.params),
                     controller_process(logs, rig_params=args.params, extra=controller_args)]
    rclpy.init()
    node = DemoNode()
    recorder = None
    rows_by_phase: dict[str, list] = {}
    try:
        start_processes(processes, args.startup_timeout)
        lifecycle = LifecycleClient(node, spin=node.spin)
        print("[demo] waiting for the driver ...", file=sys.stderr)
        lifecycle.wait_ready(args.startup_timeout)
        recorder = McapRecorder(node, out / "gait_demo.mcap", {
            topics.RIG_STATE: RigState, topics.CONTROLLER_STATE: ControllerState,
            topics.ACTUATOR_COMMAND: ActuatorCommand, topics.STIFFNESS_SETPOINT: StiffnessSetpoint,
            topics.LOAD_COMMAND: LoadCommand, topics.JOINT_STATES: JointState, topics.DIAGNOSTICS: DiagnosticArray},
            qos=topics.MONITOR_QOS)
        if not lifecycle.transition("configure"):
            raise DemoError(f"driver configure failed (see {logs / 'driver.log'})")
        if not lifecycle.transition("activate"):
            raise DemoError(f"driver {_logged_failure(logs / 'driver.log', 'activate failed')}")
        def enabled() -> bool:
            rs = node.rig_state
            if rs is not None and rs.bus_state == RigState.BUS_FAULT:
                raise DemoError(f"rig fault after activation: {rs.fault_reason}")
            return rs is not None and rs.enabled
        wait_until(enabled, args.startup_timeout, node.spin, "the rig enabled")
        try:    # the demo commands the load unit; the controller claims the actuators itself
            claim_authority(node, node.get_fully_qualified_name(), CommandAuthority.Request.RESOURCE_LOAD_UNIT,
                            node.spin, args.startup_timeout)
        except (TimeoutError, RuntimeError) as exc:
            raise DemoError(str(exc)) from None
        print("[demo] rig enabled; running the stance phase", file=sys.stderr)
        t_start = time.monotonic()
        for phase in args.phases:
            cfg = plan.targets[phase]
            targets = (float(cfg.get("pitch_stiffness", math.nan)), float(cfg.get("roll_stiffness", math.nan)))
            rows: list[dict] = []
            # Settle at the stance's first pose and load before the clock of the phase starts.
            bar = Progress(args.settle + args.stance_duration, phase)
            t0 = time.monotonic()
            period = 1.0 / args.rate
            next_tick = t0
            while True:
                now = time.monotonic()
                elapsed = now - t0
                if elapsed >= args.settle + args.stance_duration:
                    break
                stance_t = max(0.0, elapsed - args.settle)
                pct = 100.0 * stance_t / args.stance_duration
                pitch = float(np.interp(pct, pct_grid, pitch_grid))
                torque = float(np.interp(pct, pct_grid, torque_grid))
                node.publish(pitch, torque, phase, targets)
                if elapsed >= args.settle:
                    rows.append(sample_row(params, node, now - t_start, phase, pct, pitch, torque, targets, truth))
                if node.rig_state is not None and node.rig_state.bus_state == RigState.BUS_FAULT:
                    raise DemoError(f"rig fault during the demo: {node.rig_state.fault_reason}")
                bar.update(elapsed)
                next_tick += period
                while time.monotonic() < next_tick:
                    node.spin(max(0.0, next_tick - time.monotonic()))
            bar.close()
            rows_by_phase[phase] = rows
        node.release_load()
        lifecycle.transition("deactivate")
    finally:
        if recorder is not None:
            recorder.close()
        for proc in reversed(processes):
            proc.stop()
        node.destroy_node()
        rclpy.try_shutdown()

    all_rows = [r for rows in rows_by_phase.values() for r in rows]
    report.write_csv(out / "gait_demo.csv", all_rows)
    summaries = {phase: report.phase_summary(rows) for phase, rows in rows_by_phase.items()}
    report.add_energy_budgets(summaries, rows_by_phase, params)
    plots = report.plot_report(out, rows_by_phase, scale)
    table = report.summary_table(summaries, scale, profile.body_mass)
    (out / "summary.json").write_text(json.dumps({"torque_scale": scale, "phases": summaries,
                                                 "thesis_rigid_actuators": report.thesis_rigid_figure(),
                                                 "recorded_messages": recorder.counts if recorder else {}},
                                                indent=2))
    (out / "summary.txt").write_text(table + "\n")
    print(table)
    print(f"\nwritten: {out / 'gait_demo.mcap'}, {out / 'gait_demo.csv'}, {', '.join(str(p) for p in plots)}, "
          f"{out / 'summary.json'}")
    return 0


def _logged_failure(log: Path, marker: str) -> str:
    """The driver's own line for a failed transition (its reason), else `marker` and where to look."""
    try:
        lines = [line for line in log.read_text().splitlines() if marker in line]
    except OSError:
        lines = []
    if not lines:
        return f"{marker} (see {log})"
    line = lines[-1]
    return line[line.index(marker):]


def _interrupt(*_):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="gait_demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="out/gait_demo", help="output directory (default: out/gait_demo)")
    parser.add_argument("--stance-duration", type=float, default=20.0, help="rig time per stance replay [s]")
    parser.add_argument("--settle", type=float, default=3.0, help="settling time at the first stance point [s]")
    parser.add_argument("--rate", type=float, default=50.0, help="setpoint and sampling rate [Hz]")
    parser.add_argument("--margin", type=float, default=0.9, help="fraction of the rig-admissible gait load")
    parser.add_argument("--phases", nargs="+", default=["predefined_stiffness", "energy_optimal"],
                        choices=sorted(PHASE_OBJECTIVES))
    parser.add_argument("--startup-timeout", type=float, default=30.0, help="[s]")
    parser.add_argument("--truth", default=None, metavar="PATH",
                        help="the simulated rig's own true parameters and imperfections (a vsm_sim truth file, "
                             "e.g. ros2_ws/src/vsm_sim/config/truth_moderate.yaml); "
                             "default: the ideal rig of config/rig.yaml")
    parser.add_argument("--force-loop", action=argparse.BooleanOptionalAction, default=False,
                        help="the controller's force-based loop (parameter force_loop, thesis 5) "
                             "on or off (default off)")
    parser.add_argument("--params", default=None, metavar="PATH",
                        help="rig parameters the driver, the controller and the demo use (config/rig.yaml format, "
                             "e.g. the output of ./vsm calibrate); default: config/rig.yaml")
    parser.add_argument("--rig", choices=("process", "in-driver"), default="process",
                        help="simulated rig as its own process behind a loopback CAN bridge (default, 10 ms "
                             "cycle) or beside the driver in one process on the virtual bus (2 ms cycle, "
                             "vsm_bringup rig_with_driver)")
    args, _ros_args = parser.parse_known_args(argv if argv is not None else sys.argv[1:])
    # Ctrl-C and SIGTERM unwind through the finally clause, which stops every child process.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        return run(args)
    except (DemoError, TimeoutError) as exc:
        # The rig refused or faulted: one line with the reason (the processes' logs hold the rest).
        print(f"[demo] failed: {exc}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        print("\n[demo] interrupted: every process stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
