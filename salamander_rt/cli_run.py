"""``run`` and ``log``: walking, dry runs and the MCAP log (the command-line layer: it prints)."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from salamander_rt.cli_common import host_port, with_torque_limit
from salamander_rt.cli_viz import fan_out, start_live_view
from salamander_rt.config import Calibration, load_calibration
from salamander_rt.errors import SalamanderError
from salamander_rt.realtime import limit_cpu_wakeup_latency, use_realtime_priority
from salamander_rt.sim.terrain import Ground

if TYPE_CHECKING:
    from salamander_rt.mocap.natnet_source import NatNetSource


def print_joint_table(calibration: Calibration) -> None:
    robot = calibration.robot
    print(f"{robot.name}: {len(robot.joints)} joints at {robot.control_rate_hz:g} Hz")
    print(f"  {'joint':<16}{'servo':<8}{'bus':<8}{'id':>3}{'sign':>5}{'min rad':>9}{'max rad':>9}{'rest':>7}")
    for j in robot.joints:
        limits = f"{j.min_rad:>9.3f}{j.max_rad:>9.3f}{j.rest_rad:>7.3f}"
        print(f"  {j.name:<16}{j.servo.name:<8}{j.bus:<8}{j.servo_id:>3}{j.sign:>5}{limits}")


def cmd_run(args: argparse.Namespace) -> int:
    from salamander_rt.backends.registry import backend_class
    from salamander_rt.control.spine import make_spine_controller
    from salamander_rt.eval.logging_session import default_log_path, open_recorder
    from salamander_rt.eval.walk import make_clock, run_walk
    from salamander_rt.runtime.clock import SimClock

    backend_type = backend_class(args.backend)
    calibration = with_torque_limit(load_calibration(args.config), args.torque_limit)
    target = (calibration.twin.target_distance_m, 0.0)
    spine = make_spine_controller(args.spine, calibration.robot, policy=args.policy, target_xy_m=target)
    policy = getattr(spine, "policy", None)
    if args.terrain != "flat" and args.backend != "sim":
        raise SalamanderError(
            f"--terrain {args.terrain}: only the sim backend has terrain; the real floor is what it is"
        )
    options: dict[str, object] = {}
    if args.backend == "sim":
        from salamander_rt.sim.twin import Twin

        twin = Twin(calibration, Ground(args.terrain, args.seed).preset)
        twin.set_terrain_seed(args.seed)
        options = {"spine_locked": spine.locks_spine, "seed": args.seed, "twin": twin}
    elif args.backend == "dynamixel":
        options = {"port": args.port}
    backend = backend_type(calibration, **options)
    print_joint_table(calibration)
    pacing = ", real time" if args.realtime else ""
    clock = make_clock(backend, args.realtime)
    lockstep = isinstance(clock, SimClock)  # simulated time: the log and the view may wait, never drop
    mocap = open_mocap(args)
    recorder = None
    if not args.no_log:
        path = default_log_path(args.log, args.backend)
        recorder = open_recorder(
            path,
            calibration,
            args.backend,
            args.spine,
            clock.now(),
            {"duration_s": str(args.duration), "terrain": args.terrain, "seed": str(args.seed)},
            lossless=lockstep,
            policy=policy,
            process=not lockstep,
        )
        print(f"logging to {path}")
        if mocap is not None:
            mocap.events = recorder.event
    ground = Ground(args.terrain, args.seed)
    viewer = start_live_view(args.rerun, calibration, lossless=lockstep, ground=ground) if args.rerun else None
    sinks = [s for s in (recorder, viewer) if s is not None]
    observers = [s.put for s in sinks]
    events = fan_out([s.event for s in sinks]) if sinks else None
    print(f"walking {args.duration:g} s on {args.backend} (spine {args.spine}{pacing}) ...", flush=True)
    if args.cpu_wakeup_latency >= 0:
        limit_cpu_wakeup_latency(args.cpu_wakeup_latency)
    if args.realtime_priority:
        use_realtime_priority(args.realtime_priority, "control loop")  # this thread only: set after the others
    outcome = "error"
    try:
        if args.dry_run:
            from salamander_rt.eval.bringup import dry_run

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
            observers=observers,
            events=events,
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
        if viewer is not None:
            viewer.close()
    print_result(result.as_dict())
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result.as_dict(), indent=2) + "\n", encoding="utf-8")
    return 0


def open_mocap(args: argparse.Namespace) -> NatNetSource | None:
    """The NatNet listener, opened before anything is logged or energised."""
    if args.mocap is None:
        return None
    from salamander_rt.mocap.natnet_source import NatNetSource

    address, port = host_port(args.mocap, "--mocap")
    try:
        return NatNetSource(body_id=args.mocap_body, address=address, port=port)
    except OSError as exc:
        raise SalamanderError(f"--mocap {args.mocap}: cannot listen there ({exc.strerror}); pick a free port") from None


def print_result(values: dict[str, object]) -> None:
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


def cmd_log(args: argparse.Namespace) -> int:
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
