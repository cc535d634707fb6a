"""``daemon`` and ``ctl``: the service and its local control client (command-line layer: it prints)."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from salamander_rt.cli_run import open_mocap, print_joint_table
from salamander_rt.config import load_calibration
from salamander_rt.config_daemon import DEFAULT_SOCKET, DaemonConfig
from salamander_rt.errors import SalamanderError

if TYPE_CHECKING:
    from salamander_rt.runtime.daemon import Daemon

log = logging.getLogger(__name__)


def add_daemon_parsers(sub: Any) -> None:
    """The ``daemon`` and ``ctl`` subcommands (``sub`` is the top-level subparsers action)."""
    daemon = sub.add_parser("daemon", help="run as a service: arm and walk on command, sd_notify, control socket")
    daemon.add_argument("--config", type=Path, default=None, metavar="PATH", help="calibration folder or robot.toml")
    daemon.add_argument("--backend", default="dynamixel", help="robot backend (default: dynamixel)")
    daemon.add_argument("--port", default=None, metavar="PATH", help="dynamixel backend: serial port")
    daemon.add_argument("--spine", default="off", help="spine controller: off, sine or policy (ONNX)")
    daemon.add_argument("--policy", type=Path, default=None, metavar="FILE", help="--spine policy: the ONNX file")
    daemon.add_argument("--socket", type=Path, default=None, metavar="PATH", help=f"default {DEFAULT_SOCKET}")
    daemon.add_argument("--autostart", action="store_true", help="arm at start-up (overrides daemon.autostart)")
    daemon.add_argument("--log", type=Path, default=Path("logs"), metavar="DIR", help="MCAP folder (default logs/)")
    daemon.add_argument("--no-log", action="store_true", help="do not write an MCAP")
    daemon.add_argument("--mocap", default=None, metavar="ADDR:PORT", help="NatNet stream of the torso pose")
    daemon.add_argument("--mocap-body", type=int, default=1, metavar="ID", help="rigid body id of the torso")
    daemon.add_argument("--realtime-priority", type=int, default=None, metavar="N", help="SCHED_FIFO for the loop")
    daemon.add_argument(
        "--cpu-wakeup-latency",
        type=int,
        default=None,
        metavar="US",
        help="keep CPUs out of idle states slower than US to leave (overrides daemon.cpu_wakeup_latency_us)",
    )

    ctl = sub.add_parser("ctl", help="talk to a running daemon over its control socket")
    ctl.add_argument("--socket", type=Path, default=Path(DEFAULT_SOCKET), metavar="PATH")
    ctl.add_argument("action", choices=("status", "arm", "walk", "stop", "disarm", "set"))
    ctl.add_argument("assignment", nargs="?", default=None, metavar="KEY=VALUE", help="for set, e.g. frequency_hz=0.8")


def effective_daemon_config(config: DaemonConfig, args: argparse.Namespace) -> DaemonConfig:
    from dataclasses import replace

    changes: dict[str, Any] = {}
    if args.socket is not None:
        changes["socket"] = str(args.socket)
    if args.autostart:
        changes["autostart"] = True
    if args.realtime_priority is not None:
        changes["realtime_priority"] = args.realtime_priority
    if args.cpu_wakeup_latency is not None:
        changes["cpu_wakeup_latency_us"] = args.cpu_wakeup_latency
    return replace(config, **changes)


def cmd_daemon(args: argparse.Namespace) -> int:
    from salamander_rt.backends.registry import backend_class
    from salamander_rt.control.spine import make_spine_controller
    from salamander_rt.control.supervisor import Supervisor
    from salamander_rt.eval.logging_session import default_log_path, open_recorder
    from salamander_rt.realtime import limit_cpu_wakeup_latency, lock_memory
    from salamander_rt.runtime.clock import MonotonicClock
    from salamander_rt.runtime.control_socket import ControlSocket
    from salamander_rt.runtime.daemon import Daemon
    from salamander_rt.runtime.loop import ControlLoop
    from salamander_rt.runtime.sdnotify import SdNotify

    calibration = load_calibration(args.config)
    robot = calibration.robot
    config = effective_daemon_config(robot.daemon, args)
    target = (calibration.twin.target_distance_m, 0.0)
    spine = make_spine_controller(args.spine, robot, policy=args.policy, target_xy_m=target)
    policy = getattr(spine, "policy", None)
    options: dict[str, object] = {"port": args.port} if args.backend == "dynamixel" else {}
    if args.backend == "sim":
        options = {"spine_locked": spine.locks_spine}
    backend = backend_class(args.backend)(calibration, **options)
    supervisor = Supervisor(robot)
    print_joint_table(calibration)
    print("safety supervisor (effective limits):")
    for line in supervisor.limits_table():
        print(f"  {line}")
    if config.mlockall:
        lock_memory()
    if config.cpu_wakeup_latency_us >= 0:
        limit_cpu_wakeup_latency(config.cpu_wakeup_latency_us)
    clock = MonotonicClock()
    mocap = open_mocap(args)
    recorder = None
    if not args.no_log:
        path = default_log_path(args.log, f"daemon-{args.backend}")
        recorder = open_recorder(
            path,
            calibration,
            args.backend,
            args.spine,
            clock.now(),
            {"mode": "daemon"},
            policy=policy,
            process=True,
        )
        print(f"logging to {path}")
    record_event = recorder.event if recorder is not None else None

    def events(time_s: float, level: int, text: str) -> None:
        log.log(level, "%s", text)
        if record_event is not None:
            record_event(time_s, level, text)

    observer = recorder.put if recorder is not None else None
    loop = ControlLoop(backend, clock, robot, spine, observer=observer, events=events, mocap=mocap, safety=supervisor)
    notify = SdNotify()
    if notify.enabled:
        print(f"sd_notify: {notify.address!r}, watchdog {notify.watchdog_s} s", flush=True)
    daemon = Daemon(loop, supervisor, config, notify)
    control = ControlSocket(Path(config.socket), daemon.submit, mode=config.socket_mode)
    outcome = "error"
    try:
        try:
            control.start()
        except OSError as exc:
            raise SalamanderError(
                f"cannot create the control socket {config.socket} ({exc.strerror}); under systemd the unit's "
                "RuntimeDirectory= makes its folder, otherwise pass --socket PATH"
            ) from None
        code = run_daemon_thread(daemon)
        outcome = "completed" if code == 0 else "fault"
    finally:
        control.close()
        if mocap is not None:
            mocap.close()
        if recorder is not None:
            recorder.close({"outcome": outcome})
        notify.close()
    if daemon.error is not None:
        raise daemon.error
    print("daemon stopped; torque off", flush=True)
    return code


def run_daemon_thread(daemon: Daemon) -> int:
    """The control thread runs the daemon; this (main) thread takes SIGTERM/SIGINT and waits."""
    result: list[int] = []

    def handler(signum: int, frame: FrameType | None) -> None:
        daemon.request_stop()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    thread = threading.Thread(target=lambda: result.append(daemon.run()), name="control")
    thread.start()
    try:
        while thread.is_alive():
            thread.join(0.2)  # wakes for signals
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
    return result[0] if result else 1


def cmd_ctl(args: argparse.Namespace) -> int:
    from salamander_rt.runtime.control_socket import request

    message: dict[str, Any] = {"cmd": args.action}
    if args.action == "set":
        key, sep, value = (args.assignment or "").partition("=")
        if not sep or not key:
            raise SalamanderError("ctl set needs KEY=VALUE, e.g. `salamander-rt ctl set frequency_hz=0.8`")
        try:
            message.update(key=key, value=float(value))
        except ValueError:
            raise SalamanderError(f"ctl set {key}={value}: {value!r} is not a number") from None
    try:
        reply = request(args.socket, message)
    except FileNotFoundError:
        raise SalamanderError(
            f"no daemon listening at {args.socket}; is it running? (systemctl status salamander-rt)"
        ) from None
    except PermissionError:
        raise SalamanderError(
            f"permission denied on {args.socket}: add your user to the daemon's group (salamander) and log in again"
        ) from None
    except (ConnectionError, TimeoutError, OSError) as exc:
        raise SalamanderError(f"control socket {args.socket}: {exc}") from None
    print(json.dumps(reply, indent=2))
    return 0 if reply.get("ok") else 1
