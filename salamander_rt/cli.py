"""``salamander-rt`` command line: the parser and the dispatch; the commands live in ``cli_run``,
``cli_hw`` and ``cli_viz``. The ``cli*`` modules are the only ones that print."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from salamander_rt import __version__
from salamander_rt.cli_calibrate import add_calibrate_parser, cmd_calibrate
from salamander_rt.cli_common import positive_float
from salamander_rt.cli_daemon import add_daemon_parsers, cmd_ctl, cmd_daemon
from salamander_rt.cli_hw import cmd_emulate, cmd_pose, cmd_scan, cmd_servo
from salamander_rt.cli_policy import add_policy_commands
from salamander_rt.cli_run import cmd_log, cmd_run
from salamander_rt.cli_viz import add_rerun_option, add_viz_parsers, cmd_compare, cmd_replay
from salamander_rt.errors import SalamanderError

log = logging.getLogger("salamander_rt")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="salamander-rt", description="Control host for the salamander robot and its MuJoCo twin."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="walk for a while and print the paper's metrics")
    run.add_argument("--backend", default="sim", help="robot backend (default: sim, the in-process twin)")
    run.add_argument(
        "--spine", default="off", help="spine controller: off (8-joint, spine held straight), sine or policy (ONNX)"
    )
    run.add_argument(
        "--policy",
        type=Path,
        default=None,
        metavar="FILE",
        help="--spine policy: ONNX file (default policies/spine_sac.onnx)",
    )
    run.add_argument(
        "--terrain", default="flat", choices=("flat", "easy", "hard"), help="sim backend: ground (default flat)"
    )
    run.add_argument(
        "--duration", type=positive_float, default=24.0, metavar="S", help="walking time in s (default 24)"
    )
    run.add_argument("--realtime", action="store_true", help="pace the loop by the wall clock")
    run.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="PATH",
        help="calibration folder or robot.toml (default calibration/)",
    )
    run.add_argument(
        "--seed", type=int, default=0, metavar="N", help="seed of the twin's initial-state perturbation (default 0)"
    )
    run.add_argument("--json", type=Path, default=None, metavar="PATH", help="also write the metrics as JSON")
    run.add_argument(
        "--port", default=None, metavar="PATH", help="dynamixel backend: serial port (overrides robot.toml)"
    )
    run.add_argument(
        "--log", type=Path, default=Path("logs"), metavar="DIR", help="folder of the run's MCAP (default logs/)"
    )
    run.add_argument("--no-log", action="store_true", help="do not write an MCAP")
    run.add_argument(
        "--mocap",
        default=None,
        metavar="ADDR:PORT",
        help="NatNet stream to listen to (unicast address or multicast group)",
    )
    run.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        metavar="N",
        help="run the control loop's thread at SCHED_FIFO priority N (needs root or LimitRTPRIO)",
    )
    run.add_argument(
        "--cpu-wakeup-latency",
        type=int,
        default=-1,
        metavar="US",
        help="keep CPUs out of idle states slower than US to leave (/dev/cpu_dma_latency; 0 for a control host)",
    )
    run.add_argument("--mocap-body", type=int, default=1, metavar="ID", help="rigid body id of the torso (default 1)")

    run.add_argument("--dry-run", action="store_true", help="arm and read (and log) only: torque is never enabled")
    run.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        metavar="FRACTION",
        help="cap every servo's torque limit (first motion)",
    )
    add_rerun_option(run)

    servo = sub.add_parser("servo", help="provision or inspect single servos")
    servo_sub = servo.add_subparsers(dest="servo_command", required=True)
    prov = servo_sub.add_parser("provision", help="make the one connected servo the given joint (id, baud, limits)")
    prov.add_argument("--port", required=True, metavar="PATH")
    prov.add_argument("--joint", required=True, metavar="NAME", help="joint name from robot.toml")
    prov.add_argument("--config", type=Path, default=None, metavar="PATH")
    order = servo_sub.add_parser("order", help="the order to add and provision servos one at a time")
    order.add_argument("--config", type=Path, default=None, metavar="PATH")
    info_cmd = servo_sub.add_parser("info", help="dump a servo's control table with names and units")
    info_cmd.add_argument("--port", required=True, metavar="PATH")
    info_cmd.add_argument("--id", type=int, default=1, help="servo id (default 1)")
    info_cmd.add_argument("--baud", type=int, default=1_000_000)

    pose = sub.add_parser("pose", help="move slowly to a named pose and hold it")
    pose.add_argument("name", choices=("rest", "zero"))
    pose.add_argument("--backend", default="dynamixel")
    pose.add_argument("--port", default=None, metavar="PATH")
    pose.add_argument("--config", type=Path, default=None, metavar="PATH")
    pose.add_argument("--ramp-s", type=positive_float, default=3.0, help="time to reach the pose (default 3 s)")
    pose.add_argument("--hold-s", type=float, default=5.0, help="how long to hold it (default 5 s; Ctrl-C ends it)")
    pose.add_argument("--torque-limit", type=float, default=None, metavar="FRACTION")

    log_cmd = sub.add_parser("log", help="inspect MCAP logs")
    log_sub = log_cmd.add_subparsers(dest="log_command", required=True)
    info = log_sub.add_parser("info", help="duration, topics, rates, drops, gaps, finished or not")
    info.add_argument("file", type=Path, metavar="FILE")

    scan = sub.add_parser("scan", help="list the servos that answer on a port (both protocols)")
    scan.add_argument("--port", required=True, metavar="PATH", help="serial port, e.g. /dev/u2d2")
    scan.add_argument("--baud", type=int, default=None, help="baud rate (default: the bus's in robot.toml)")
    scan.add_argument("--max-id", type=int, default=252, help="highest id to ping (default 252)")
    scan.add_argument("--config", type=Path, default=None, metavar="PATH", help="calibration to compare with")

    emulate = sub.add_parser("emulate", help="serve emulated servos on a pty (hardware-in-the-loop)")
    emulate.add_argument(
        "--link",
        action="append",
        required=True,
        metavar="[BUS=]PATH",
        help="symlink to create for the bus's pty (repeat per bus)",
    )
    emulate.add_argument("--config", type=Path, default=None, metavar="PATH", help="calibration folder or robot.toml")
    mode = emulate.add_mutually_exclusive_group()
    mode.add_argument(
        "--physics", dest="physics", action="store_true", default=True, help="servos backed by the twin (default)"
    )
    mode.add_argument("--static", dest="physics", action="store_false", help="servos that hold whatever they are told")
    emulate.add_argument(
        "--fault", action="append", default=[], metavar="SPEC", help="inject a fault (see docs/hardware.md)"
    )
    emulate.add_argument("--latency-ms", type=float, default=1.0, help="USB latency timer model (default 1 ms)")
    emulate.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    emulate.add_argument(
        "--realtime-priority",
        type=int,
        default=0,
        metavar="N",
        help="run the emulator at SCHED_FIFO priority N, as servo firmware never waits for a CPU (needs root)",
    )
    emulate.add_argument(
        "--factory-new", action="store_true", help="every servo as shipped: id 1, 1 Mbps, 500 us delay"
    )
    emulate.add_argument(
        "--connected",
        type=int,
        default=None,
        metavar="N",
        help="only the first N servos plugged in; SIGUSR1 plugs the next",
    )
    emulate.add_argument(
        "--start-baud",
        action="append",
        default=[],
        metavar="JOINT=BAUD",
        help="that joint's servo starts at another baud",
    )
    emulate.add_argument(
        "--offset",
        action="append",
        default=[],
        metavar="JOINT=TICKS",
        help="that joint's servo horn is mounted TICKS off robot.toml's zero (for calibrate zero)",
    )
    emulate.add_argument("--mocap", default=None, metavar="HOST:PORT", help="publish the twin's torso pose as NatNet")
    emulate.add_argument("--mocap-rate", type=float, default=120.0, metavar="HZ", help="mocap frame rate (default 120)")
    emulate.add_argument("--mocap-latency-ms", type=float, default=4.0, help="capture-to-send latency (default 4 ms)")
    emulate.add_argument("--mocap-jitter-ms", type=float, default=0.5, help="latency jitter (default 0.5 ms)")
    emulate.add_argument("--mocap-dropout-pct", type=float, default=0.0, help="frames lost (default 0 %%)")
    emulate.add_argument("--mocap-z-up", action="store_true", help="send Z-up poses instead of Motive's Y-up")
    emulate.add_argument(
        "--journal", type=Path, default=None, metavar="PATH", help="write what the servos saw as JSON at exit"
    )
    COMMANDS.update(add_policy_commands(sub))
    add_viz_parsers(sub)
    add_daemon_parsers(sub)
    add_calibrate_parser(sub)
    return parser


COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {
    "run": cmd_run,
    "scan": cmd_scan,
    "emulate": cmd_emulate,
    "log": cmd_log,
    "servo": cmd_servo,
    "pose": cmd_pose,
    "replay": cmd_replay,
    "compare": cmd_compare,
    "daemon": cmd_daemon,
    "ctl": cmd_ctl,
    "calibrate": cmd_calibrate,
}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(name)s: %(message)s"
    )
    try:
        return COMMANDS[args.command](args)
    except SalamanderError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted; torque is off", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
