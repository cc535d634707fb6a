"""``scan``, ``servo``, ``pose`` and ``emulate``: the bus and bring-up (command-line layer: it prints)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from salamander_rt.cli_common import host_port, with_torque_limit
from salamander_rt.config import Calibration, load_calibration
from salamander_rt.realtime import use_realtime_priority

if TYPE_CHECKING:
    from salamander_rt.sim.emulator.mocap_stream import MocapStreamConfig


def cmd_servo(args: argparse.Namespace) -> int:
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


def cmd_pose(args: argparse.Namespace) -> int:
    from salamander_rt.backends.registry import backend_class
    from salamander_rt.eval.bringup import move_to_pose, pose_target
    from salamander_rt.eval.walk import make_clock

    calibration = with_torque_limit(load_calibration(args.config), args.torque_limit)
    options: dict[str, object] = {"port": args.port} if args.backend == "dynamixel" else {}
    backend = backend_class(args.backend)(calibration, **options)
    target = pose_target(calibration.robot, args.name)
    print(f"moving to the {args.name} pose over {args.ramp_s:g} s, holding {args.hold_s:g} s ...", flush=True)
    move_to_pose(backend, calibration.robot, make_clock(backend, True), target, args.ramp_s, args.hold_s)
    print("done; torque off")
    return 0


def cmd_scan(args: argparse.Namespace) -> int:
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


def parse_links(specs: list[str], calibration: Calibration) -> dict[str, Path]:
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


def mocap_stream(args: argparse.Namespace) -> MocapStreamConfig | None:
    if args.mocap is None:
        return None
    from salamander_rt.sim.emulator.mocap_stream import MocapStreamConfig

    host, port = host_port(args.mocap, "--mocap")
    return MocapStreamConfig(
        host=host,
        port=port,
        rate_hz=args.mocap_rate,
        latency_ms=args.mocap_latency_ms,
        jitter_ms=args.mocap_jitter_ms,
        dropout_pct=args.mocap_dropout_pct,
        y_up=not args.mocap_z_up,
    )


def joint_integers(specs: list[str], option: str, example: str) -> dict[str, int]:
    """``JOINT=N`` options (``--start-baud``, ``--offset``); N may be negative."""
    from salamander_rt.errors import ConfigError

    out = {}
    for spec in specs:
        joint, _, value = spec.partition("=")
        if not value.removeprefix("-").isdigit():
            raise ConfigError(option, spec, f"expected JOINT=INTEGER, e.g. {example}")
        out[joint] = int(value)
    return out


def start_bauds(specs: list[str]) -> dict[str, int]:
    return joint_integers(specs, "--start-baud", "spine=57600")


def cmd_emulate(args: argparse.Namespace) -> int:
    from salamander_rt.sim.emulator.faults import parse_faults
    from salamander_rt.sim.emulator.server import Emulator

    calibration = load_calibration(args.config)
    emulator = Emulator(
        calibration,
        parse_links(args.link, calibration),
        physics=args.physics,
        faults=parse_faults(args.fault),
        latency_s=args.latency_ms / 1000.0,
        seed=args.seed,
        mocap=mocap_stream(args),
        factory_new=args.factory_new,
        connected=args.connected,
        start_bauds=start_bauds(args.start_baud),
        offsets_ticks=joint_integers(args.offset, "--offset", "LF_elevation=-12"),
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
