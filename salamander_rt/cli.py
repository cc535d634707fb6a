"""``salamander-rt`` command line: the only module that prints."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from salamander_rt import __version__
from salamander_rt.config import Calibration, load_calibration
from salamander_rt.errors import SalamanderError
from salamander_rt.realtime import use_realtime_priority

if TYPE_CHECKING:
    from salamander_rt.mocap.natnet_source import NatNetSource
    from salamander_rt.sim.emulator.mocap_stream import MocapStreamConfig

log = logging.getLogger("salamander_rt")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be greater than 0")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="salamander-rt", description="Control host for the salamander robot and its MuJoCo twin."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="walk for a while and print the paper's metrics")
    run.add_argument("--backend", default="sim", help="robot backend (default: sim, the in-process twin)")
    run.add_argument("--spine", default="off", help="spine controller: off (8-joint, spine held straight) or sine")
    run.add_argument(
        "--duration", type=_positive_float, default=24.0, metavar="S", help="walking time in s (default 24)"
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
    run.add_argument("--mocap-body", type=int, default=1, metavar="ID", help="rigid body id of the torso (default 1)")

    run.add_argument("--dry-run", action="store_true", help="arm and read (and log) only: torque is never enabled")
    run.add_argument(
        "--torque-limit",
        type=float,
        default=None,
        metavar="FRACTION",
        help="cap every servo's torque limit (first motion)",
    )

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
    pose.add_argument("--ramp-s", type=_positive_float, default=3.0, help="time to reach the pose (default 3 s)")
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
    emulate.add_argument("--mocap", default=None, metavar="HOST:PORT", help="publish the twin's torso pose as NatNet")
    emulate.add_argument("--mocap-rate", type=float, default=120.0, metavar="HZ", help="mocap frame rate (default 120)")
    emulate.add_argument("--mocap-latency-ms", type=float, default=4.0, help="capture-to-send latency (default 4 ms)")
    emulate.add_argument("--mocap-jitter-ms", type=float, default=0.5, help="latency jitter (default 0.5 ms)")
    emulate.add_argument("--mocap-dropout-pct", type=float, default=0.0, help="frames lost (default 0 %%)")
    emulate.add_argument("--mocap-z-up", action="store_true", help="send Z-up poses instead of Motive's Y-up")
    emulate.add_argument(
        "--journal", type=Path, default=None, metavar="PATH", help="write what the servos saw as JSON at exit"
    )
    return parser


def _print_joint_table(calibration: Calibration) -> None:
    robot = calibration.robot
    print(f"{robot.name}: {len(robot.joints)} joints at {robot.control_rate_hz:g} Hz")
    print(f"  {'joint':<16}{'servo':<8}{'bus':<8}{'id':>3}{'sign':>5}{'min rad':>9}{'max rad':>9}{'rest':>7}")
    for j in robot.joints:
        limits = f"{j.min_rad:>9.3f}{j.max_rad:>9.3f}{j.rest_rad:>7.3f}"
        print(f"  {j.name:<16}{j.servo.name:<8}{j.bus:<8}{j.servo_id:>3}{j.sign:>5}{limits}")


def _cmd_run(args: argparse.Namespace) -> int:
    from salamander_rt.backends.registry import backend_class
    from salamander_rt.control.spine import make_spine_controller
    from salamander_rt.eval.logging_session import default_log_path, open_recorder
    from salamander_rt.eval.walk import make_clock, run_walk
    from salamander_rt.runtime.clock import SimClock

    backend_type = backend_class(args.backend)
    calibration = _with_torque_limit(load_calibration(args.config), args.torque_limit)
    spine = make_spine_controller(args.spine, calibration.robot)
    options: dict[str, object] = {}
    if args.backend == "sim":
        options = {"spine_locked": spine.locks_spine, "seed": args.seed}
    elif args.backend == "dynamixel":
        options = {"port": args.port}
    backend = backend_type(calibration, **options)
    _print_joint_table(calibration)
    pacing = ", real time" if args.realtime else ""
    clock = make_clock(backend, args.realtime)
    mocap = _open_mocap(args)
    recorder = None
    if not args.no_log:
        path = default_log_path(args.log, args.backend)
        recorder = open_recorder(
            path,
            calibration,
            args.backend,
            args.spine,
            clock.now(),
            {"duration_s": str(args.duration)},
            lossless=isinstance(clock, SimClock),
        )
        print(f"logging to {path}")
        if mocap is not None:
            mocap.events = recorder.event
    print(f"walking {args.duration:g} s on {args.backend} (spine {args.spine}{pacing}) ...", flush=True)
    if args.realtime_priority:
        use_realtime_priority(args.realtime_priority, "control loop")  # this thread only: set after the others
    outcome = "error"
    try:
        if args.dry_run:
            from salamander_rt.eval.bringup import dry_run

            observers = [recorder.put] if recorder else []
            ticks = dry_run(backend, calibration.robot, clock, args.duration, observers=observers, mocap=mocap)
            outcome = "completed"
            print(
                f"dry run: {ticks} reads of every servo at {calibration.robot.control_rate_hz:g} Hz; "
                "torque never enabled"
            )
            return 0
        result = run_walk(
            calibration,
            backend,
            spine,
            args.duration,
            clock=clock,
            observers=[recorder.put] if recorder else [],
            events=recorder.event if recorder else None,
            mocap=mocap,
        )
        outcome = "completed"
    except SalamanderError as exc:
        if recorder is not None:
            recorder.event(clock.now(), 40, f"run stopped: {exc}")
        raise
    finally:
        if mocap is not None:
            mocap.close()
        if recorder is not None:
            recorder.close({"outcome": outcome})
    _print_result(result.as_dict())
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.as_dict(), indent=2) + "\n", encoding="utf-8")
    return 0


def _with_torque_limit(calibration: Calibration, fraction: float | None) -> Calibration:
    """``--torque-limit``: every servo's Torque Limit capped at arming (first motion on a new robot)."""
    if fraction is None:
        return calibration
    from dataclasses import replace

    from salamander_rt.errors import ConfigError

    if not 0.0 < fraction <= 1.0:
        raise ConfigError(
            "--torque-limit", str(fraction), "out of range; allowed: greater than 0 up to 1 (fraction of max torque)"
        )
    robot = calibration.robot
    return replace(calibration, robot=replace(robot, dynamixel=replace(robot.dynamixel, torque_limit=fraction)))


def _cmd_servo(args: argparse.Namespace) -> int:
    if args.servo_command == "order":
        from salamander_rt.config import provisioning_order

        for joint in provisioning_order(load_calibration(args.config).robot):
            print(joint)
        return 0
    if args.servo_command == "provision":
        from salamander_rt.backends.dxl_provision import provision

        calibration = load_calibration(args.config)
        print(f"provisioning the one servo on {args.port} as {args.joint} ...", flush=True)
        changes = provision(args.port, calibration.robot, args.joint)
        print(f"  {'register':<22}{'before':>8}{'after':>8}")
        for change in changes:
            before = "-" if change.before is None else str(change.before)
            mark = "" if change.before == change.after else "  *"
            print(f"  {change.field.name:<22}{before:>8}{change.after!s:>8}{mark}")
        print(f"{args.joint} is ready: id and limits from robot.toml, 1 Mbps")
        return 0
    from salamander_rt.backends.dxl_info import control_table_dump

    for line in control_table_dump(args.port, args.id, args.baud):
        print(line)
    return 0


def _cmd_pose(args: argparse.Namespace) -> int:
    from salamander_rt.backends.registry import backend_class
    from salamander_rt.eval.bringup import move_to_pose, pose_target
    from salamander_rt.eval.walk import make_clock

    calibration = _with_torque_limit(load_calibration(args.config), args.torque_limit)
    options: dict[str, object] = {"port": args.port} if args.backend == "dynamixel" else {}
    backend = backend_class(args.backend)(calibration, **options)
    target = pose_target(calibration.robot, args.name)
    print(f"moving to the {args.name} pose over {args.ramp_s:g} s, holding {args.hold_s:g} s ...", flush=True)
    move_to_pose(backend, calibration.robot, make_clock(backend, True), target, args.ramp_s, args.hold_s)
    print("done; torque off")
    return 0


def _open_mocap(args: argparse.Namespace) -> NatNetSource | None:
    """The NatNet listener, opened before anything is logged or energised."""
    if args.mocap is None:
        return None
    from salamander_rt.mocap.natnet_source import NatNetSource

    address, port = _host_port(args.mocap, "--mocap")
    try:
        return NatNetSource(body_id=args.mocap_body, address=address, port=port)
    except OSError as exc:
        raise SalamanderError(f"--mocap {args.mocap}: cannot listen there ({exc.strerror}); pick a free port") from None


def _print_result(values: dict[str, object]) -> None:
    def show(label: str, key: str, scale: float = 1.0, unit: str = "", fmt: str = ".2f") -> None:
        value = values.get(key)
        text = "n/a" if value is None else f"{float(value) * scale:{fmt}} {unit}".rstrip()  # type: ignore[arg-type]
        print(f"  {label:<22}{text}")

    print("result:")
    show("forward displacement", "forward_displacement_m", 100, "cm", ".1f")
    show("mean forward speed", "mean_speed_m_s", 100, "cm/s")
    show("heading change", "heading_change_deg", 1, "deg", ".1f")
    show("MDB", "mdb_m", 1, "m", ".3f")
    show("DY", "dy_m", 1, "m", ".3f")
    reached = values.get("reached_goal")
    print(
        f"  {'time to goal':<22}{values['time_to_goal_s']:.2f} s" if reached else f"  {'time to goal':<22}not reached"
    )
    print(f"  {'ticks / overruns':<22}{values['ticks']} / {values['overruns']}")
    print(
        f"  {'tick compute p50/p99':<22}{values['compute_p50_us']:.0f} / {values['compute_p99_us']:.0f} us"
        f"   (wake-up lateness p99 {values['lateness_p99_us']:.0f} us)"
    )
    show("sim time", "sim_time_s", 1, "s")
    show("wall time", "wall_time_s", 1, "s", ".3f")


def _cmd_scan(args: argparse.Namespace) -> int:
    from salamander_rt.backends.dxl_scan import compare_with_config, scan_port

    calibration = load_calibration(args.config)
    baud = args.baud or calibration.robot.buses[0].baud
    print(f"scanning {args.port} at {baud} baud, ids 0-{args.max_id}, Protocol 2.0 then 1.0 ...", flush=True)
    found = scan_port(args.port, baud, args.max_id)
    print(f"  {'proto':<6}{'id':>4}  {'model':<10}{'firmware':>9}{'voltage':>9}{'temp':>7}")
    for f in found:
        volts = f"{f.voltage_v:.1f} V" if f.voltage_v is not None else "-"
        temp = f"{f.temperature_c:.0f} C" if f.temperature_c is not None else "-"
        firmware = str(f.firmware) if f.firmware is not None else "-"
        print(f"  {f.protocol:<6}{f.servo_id:>4}  {f.model:<10}{firmware:>9}{volts:>9}{temp:>7}")
    notes = compare_with_config(found, calibration.robot)
    print(
        f"{len(found)} servo(s) answered; "
        + ("matches robot.toml" if not notes else f"{len(notes)} difference(s) from robot.toml:")
    )
    for note in notes:
        print(f"  - {note}")
    return 0 if not notes else 1


def _parse_links(specs: list[str], calibration: Calibration) -> dict[str, Path]:
    from salamander_rt.errors import ConfigError

    links: dict[str, Path] = {}
    for spec in specs:
        bus, sep, path = spec.partition("=")
        if not sep:
            if len(calibration.robot.buses) != 1:
                raise ConfigError("--link", spec, "robot.toml has several buses; write --link BUS=PATH for each")
            bus, path = calibration.robot.buses[0].name, spec
        links[bus] = Path(path)
    return links


def _host_port(spec: str, option: str) -> tuple[str, int]:
    from salamander_rt.errors import ConfigError

    host, _, port = spec.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(option, spec, "expected HOST:PORT, e.g. 127.0.0.1:1511")
    return host, int(port)


def _mocap_stream(args: argparse.Namespace) -> MocapStreamConfig | None:
    if args.mocap is None:
        return None
    from salamander_rt.sim.emulator.mocap_stream import MocapStreamConfig

    host, port = _host_port(args.mocap, "--mocap")
    return MocapStreamConfig(
        host=host,
        port=port,
        rate_hz=args.mocap_rate,
        latency_ms=args.mocap_latency_ms,
        jitter_ms=args.mocap_jitter_ms,
        dropout_pct=args.mocap_dropout_pct,
        y_up=not args.mocap_z_up,
    )


def _start_bauds(specs: list[str]) -> dict[str, int]:
    from salamander_rt.errors import ConfigError

    out = {}
    for spec in specs:
        joint, _, rate = spec.partition("=")
        if not rate.isdigit():
            raise ConfigError("--start-baud", spec, "expected JOINT=BAUD, e.g. spine=57600")
        out[joint] = int(rate)
    return out


def _cmd_emulate(args: argparse.Namespace) -> int:
    from salamander_rt.sim.emulator.faults import parse_faults
    from salamander_rt.sim.emulator.server import Emulator

    calibration = load_calibration(args.config)
    emulator = Emulator(
        calibration,
        _parse_links(args.link, calibration),
        physics=args.physics,
        faults=parse_faults(args.fault),
        latency_s=args.latency_ms / 1000.0,
        seed=args.seed,
        mocap=_mocap_stream(args),
        factory_new=args.factory_new,
        connected=args.connected,
        start_bauds=_start_bauds(args.start_baud),
    )
    emulator.install_signals()
    if args.realtime_priority:
        use_realtime_priority(args.realtime_priority, "emulator")
    emulator.open()

    mode = "physics" if args.physics else "static"

    def ready() -> None:
        for port in emulator.ports:
            print(
                f"ready: {port.link} ({port.bus_name}, {len(port.bus.servos)} servos, {mode})",
                flush=True,
            )

    try:
        emulator.serve(ready)
    finally:
        if args.journal is not None:
            emulator.write_journal(args.journal)
    print("emulator stopped", flush=True)
    return 0


def _cmd_log(args: argparse.Namespace) -> int:
    from salamander_rt.record.inspect import inspect_log

    report = inspect_log(args.file)
    print(f"{args.file}: {'finished' if report.finished else 'NOT finished (crash?) - recovered by a streaming read'}")
    print(f"  duration {report.duration_s:.2f} s, {report.messages} messages, {report.dropped} dropped records")
    print(f"  {'topic':<24}{'type':<38}{'count':>8}{'rate Hz':>9}{'max gap s':>11}")
    for t in report.topics:
        print(f"  {t.topic:<24}{t.datatype:<38}{t.count:>8}{t.rate_hz:>9.1f}{t.max_gap_s:>11.3f}")
    print(f"  /joint_states gaps longer than 2 periods: {report.gaps}")
    if not report.finished:
        print(f"  a recovery read got {report.messages} messages up to {report.duration_s:.2f} s")
    return 0


COMMANDS = {
    "run": _cmd_run,
    "scan": _cmd_scan,
    "emulate": _cmd_emulate,
    "log": _cmd_log,
    "servo": _cmd_servo,
    "pose": _cmd_pose,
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
