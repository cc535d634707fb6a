"""``make soak [SOAK_MIN=120]``: the daemon walking in HIL at 100 Hz for SOAK_MIN minutes against faults,
then an account of every slot, every trip and every fault from the run's own data; writes
``bench/soak.md`` (:mod:`bench.soak_report` computes and writes it).

The real CLI, on robot.toml as shipped (its ``[safety]`` reactions, its ``[dynamixel]`` stale budget of
5 ticks; only the log rotation is edited, every ``--rotate-s``): ``salamander-rt emulate --physics`` on a
pty with :data:`DROP_PCT` % of servo replies dropped and :data:`CORRUPT_PCT` % corrupted, its NatNet
stream with an :data:`OUTAGE_S` outage every :data:`OUTAGE_EVERY_S`, a brown-out of the servo of
:data:`REBOOT_JOINT` (``reboot:ID@T``) at :data:`REBOOT_AT` of the run and the adapter unplugged
(``unplug@T``) at :data:`UNPLUG_AT`; ``salamander-rt daemon --backend dynamixel --spine policy --mocap …``
(SCHED_FIFO 20, CPU wake-up latency 0) told to walk.

The harness polls ``ctl status`` every :data:`POLL_S`. Whenever the daemon is not walking it records
why (the status' fault and last trip) and brings it back through ``ctl``: ``walk`` when it holds,
``arm`` then ``walk`` when it is disarmed; when the adapter was unplugged (the emulator's link is
gone) it first plugs it back — a new ``emulate`` on the same link, without the timed faults. Which of
those stops an injected fault explains is the report's business, from the log. The RSS of the daemon's
process tree is sampled every :data:`SAMPLE_EVERY_S`, VM steal per CPU beside it (:mod:`bench.steal`).

Run: ``python -m bench.soak [--minutes M] [--rotate-s S] [--out bench/soak.md] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.daemon_memory import tree_rss_mb
from bench.hil import ctl, free_udp_port, wait_state
from bench.steal import StealSampler
from salamander_rt.config.calibration import Calibration, load_calibration
from salamander_rt.config.edit import edited_calibration
from salamander_rt.emulator.process import CLI, EmulatorProcess, stop_process

DROP_PCT = 1.0
CORRUPT_PCT = 0.05
"""≈ one corrupted reply every 2 s at 100 Hz (9 replies a tick)."""
OUTAGE_EVERY_S, OUTAGE_S = 180.0, 1.0
REBOOT_JOINT = "LH_protraction"
REBOOT_AT, UNPLUG_AT = 1 / 3, 2 / 3
"""When the brown-out and the unplug come, as fractions of the run (from arming)."""
EMULATOR_PRIORITY = "30"
RT_OPTIONS = ("--realtime-priority", "20", "--cpu-wakeup-latency", "0")
POLL_S = 1.0
SAMPLE_EVERY_S = 10.0
STOP_TIMEOUT_S = 60.0


@dataclass
class Recovery:
    """One time the harness brought the daemon back to walking."""

    noticed_s: float
    """Monotonic time the harness saw the daemon not walking."""
    state: str
    fault: str | None
    last_trip: str | None
    actions: list[str] = field(default_factory=list)
    """The ``ctl`` requests (and the re-plug) it took, each with whether it was answered ``ok``."""
    walking_s: float | None = None
    """When it walked again (``None``: not before the run ended)."""


@dataclass
class SoakRun:
    """What :func:`soak` collected (the report's input)."""

    minutes: float
    rotate_s: float
    outage_every_s: float
    calibration: Calibration
    """What the daemon ran on (robot.toml as shipped but the log rotation)."""
    reboot_servo: int
    started_s: float
    """Monotonic time of the first ``walk``."""
    ended_s: float
    exit_code: int | None
    crashed: int | None
    """The daemon's exit code if it ended before the harness stopped it."""
    status: dict[str, Any]
    timing: dict[str, Any]
    samples: list[tuple[float, float]]
    journals: list[dict[str, Any]]
    """One per emulator process, in order (the second starts at the re-plug)."""
    recoveries: list[Recovery]
    files: list[Path]
    daemon_log: str
    steal: StealSampler
    wall_minus_monotonic_s: tuple[float, float]
    """``time.time() - time.monotonic()`` at the start and at the end: the logs' times are wall-clock
    (the recorder's epoch plus loop time), the emulators' monotonic; the two differ by this."""


def wall_minus_monotonic() -> float:
    return time.time() - time.monotonic()


class Harness:
    """The emulator(s) and the daemon of one soak, and the ``ctl`` requests that keep it walking."""

    def __init__(self, folder: Path, minutes: float, rotate_s: float, outage_every_s: float) -> None:
        self.folder = folder
        self.minutes = minutes
        self.outage_every_s = outage_every_s
        self.socket, self.logs = folder / "control.sock", folder / "logs"
        self.mocap = f"127.0.0.1:{free_udp_port()}"
        config = edited_calibration(folder / "calibration", {"log_rotate_s": f"{rotate_s:g}"})
        self.config = config
        self.calibration = load_calibration(config)
        joint = next(j for j in self.calibration.robot.joints if j.name == REBOOT_JOINT)
        self.reboot_servo = joint.servo_id
        self.journals: list[dict[str, Any]] = []
        self.recoveries: list[Recovery] = []
        self.emulator: EmulatorProcess | None = None

    def emulator_args(self, timed_faults: bool) -> list[str]:
        args = ["--physics", "--realtime-priority", EMULATOR_PRIORITY, "--mocap", self.mocap]
        args += ["--mocap-outage", f"{self.outage_every_s:g}:{OUTAGE_S:g}"]
        args += ["--fault", f"drop:{DROP_PCT:g}", "--fault", f"corrupt:{CORRUPT_PCT:g}"]
        if timed_faults:
            duration_s = self.minutes * 60
            args += ["--fault", f"reboot:{self.reboot_servo}@{REBOOT_AT * duration_s:.1f}"]
            args += ["--fault", f"unplug@{UNPLUG_AT * duration_s:.1f}"]
        return args

    def plug_in(self, timed_faults: bool) -> None:
        """Start an emulator on the link (the first with the timed faults; a re-plug without)."""
        self.emulator = EmulatorProcess(self.folder, *self.emulator_args(timed_faults)).__enter__()

    def unplugged(self) -> bool:
        return self.emulator is not None and not self.emulator.link.exists()

    def replug(self) -> None:
        """The adapter back: the unplugged emulator stopped (its journal kept), a new one on the same link."""
        assert self.emulator is not None
        self.journals.append(self.emulator.stop())
        self.emulator.__exit__(None, None, None)
        self.emulator.log_path.replace(self.folder / f"emulator-{len(self.journals)}.log")
        self.plug_in(timed_faults=False)

    def recover(self, status: dict[str, Any], now: float) -> None:
        """The daemon is not walking: record why, then plug back / arm / walk as its state needs."""
        recovery = self.recoveries[-1] if self.recoveries and self.recoveries[-1].walking_s is None else None
        if recovery is None:
            recovery = Recovery(now, status["state"], status.get("fault"), status.get("last_trip"))
            self.recoveries.append(recovery)
        if status.get("state") == "disarmed" and self.unplugged():
            self.replug()
            recovery.actions.append("re-plug")
        if status.get("state") == "disarmed":
            reply = ctl(self.socket, "arm")
            recovery.actions.append(f"arm {'ok' if reply.get('ok') else 'refused: ' + str(reply.get('error'))}")
            status = reply
        if status.get("state") == "armed":
            reply = ctl(self.socket, "walk")
            recovery.actions.append(f"walk {'ok' if reply.get('ok') else 'refused: ' + str(reply.get('error'))}")
            if reply.get("state") == "walking":
                recovery.walking_s = time.monotonic()


def soak(minutes: float, rotate_s: float, folder: Path, outage_every_s: float = OUTAGE_EVERY_S) -> SoakRun:
    """The run of the module docstring in ``folder`` (logs, journals, the daemon's output stay there)."""
    harness = Harness(folder, minutes, rotate_s, outage_every_s)
    samples: list[tuple[float, float]] = []
    status: dict[str, Any] = {}
    timing: dict[str, Any] = {}
    crashed: int | None = None
    output = (folder / "daemon.log").open("w")
    cmd = [CLI, "daemon", "--backend", "dynamixel", "--spine", "policy", "--autostart", "--mocap", harness.mocap]
    cmd += ["--config", str(harness.config), "--socket", str(harness.socket), "--log", str(harness.logs)]
    offset_start = wall_minus_monotonic()
    with StealSampler() as steal:
        harness.plug_in(timed_faults=True)
        assert harness.emulator is not None
        cmd += ["--port", str(harness.emulator.link), *RT_OPTIONS]
        daemon = subprocess.Popen(cmd, stdout=output, stderr=subprocess.STDOUT, text=True)
        try:
            wait_state(harness.socket, "armed", daemon)
            assert ctl(harness.socket, "walk")["state"] == "walking"
            started = last_sample = time.monotonic()
            samples.append((0.0, tree_rss_mb(daemon.pid)))
            pause = threading.Event()
            while time.monotonic() - started < minutes * 60 and daemon.poll() is None:
                now = time.monotonic()
                if now - last_sample >= SAMPLE_EVERY_S:
                    last_sample = now
                    samples.append((now - started, tree_rss_mb(daemon.pid)))
                    minute, rss = samples[-1][0] / 60, samples[-1][1]
                    print(f"[soak] {minute:5.1f} min, RSS {rss:.1f} MB", file=sys.stderr, flush=True)
                with contextlib.suppress(OSError):  # the socket busy for a moment: the next poll
                    status = ctl(harness.socket, "status")
                    if status.get("state") in ("armed", "disarmed"):  # not walking (nor busy answering)
                        harness.recover(status, now)
                pause.wait(POLL_S)
            ended = time.monotonic()
            crashed = daemon.poll()
            if crashed is None:
                status = ctl(harness.socket, "status")
                timing = ctl(harness.socket, "timing", last_s=minutes * 60)
        finally:
            stop_process(daemon, STOP_TIMEOUT_S)
            output.close()
            if harness.emulator is not None:
                harness.journals.append(harness.emulator.stop())
                harness.emulator.__exit__(None, None, None)
    return SoakRun(
        minutes,
        rotate_s,
        outage_every_s,
        harness.calibration,
        harness.reboot_servo,
        started,
        ended,
        daemon.returncode,
        crashed,
        status,
        timing,
        samples,
        harness.journals,
        harness.recoveries,
        sorted(harness.logs.glob("*.mcap")),
        (folder / "daemon.log").read_text(),
        steal,
        (offset_start, wall_minus_monotonic()),
    )


def main() -> int:
    from bench.soak_report import report

    parser = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=120.0, help="how long to walk (default 120, as the report's)")
    parser.add_argument("--rotate-s", type=float, default=600.0, help="log rotation period (default 600)")
    parser.add_argument(
        "--outage-every-s",
        type=float,
        default=OUTAGE_EVERY_S,
        help=f"a mocap outage every this long (default {OUTAGE_EVERY_S:g}; shorter for a short soak)",
    )
    parser.add_argument("--out", type=Path, default=None, metavar="FILE", help="write the report (bench/soak.md)")
    parser.add_argument(
        "--keep", type=Path, default=None, metavar="DIR", help="work in DIR and keep it (logs, journals)"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        try:
            result = soak(args.minutes, args.rotate_s, folder, args.outage_every_s)
        except Exception:
            log = folder / "daemon.log"
            if log.exists():  # what the daemon said is the explanation
                print(log.read_text()[-5000:], file=sys.stderr)
            raise
        text, checks = report(result)
    print(text)
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
