"""Two buses — the legs (XL-320, Protocol 2.0) on one adapter, the spine (AX-12A, Protocol 1.0) on a
second — against the emulator serving both links: the real CLI walks, every servo is read on its own
bus, and the two buses' reads are on their wires at the same time (the control thread sends both
buses' instructions, then takes each reply as it is due)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np

from bench.common import two_bus_calibration
from salamander_rt.backends.dynamixel.backend import DynamixelBackend
from salamander_rt.backends.dynamixel.bus import DxlBus
from salamander_rt.config.calibration import load_calibration
from salamander_rt.core.frames import JointCommand
from tests.support.emulator_process import EmulatorProcess, run_cli, vm_tolerant_config

BUSES = ("u2d2", "spine")


def emulated(tmp_path: Path, *args: str) -> tuple[EmulatorProcess, Path]:
    """The emulator serving both buses of a two-bus robot.toml, and that robot.toml's folder."""
    config = two_bus_calibration(tmp_path / "calibration", tmp_path / "u2d2", tmp_path / "spine", vm_tolerant_config())
    return EmulatorProcess(tmp_path, "--config", str(config), "--realtime-priority", "20", *args, buses=BUSES), config


def test_a_walk_on_two_buses_reads_each_servo_on_its_own_bus(tmp_path: Path) -> None:
    process, config = emulated(tmp_path, "--physics")
    with process as emulator:
        out = tmp_path / "run.json"
        done = run_cli("run", "--backend", "dynamixel", "--config", str(config), "--duration", "3", "--json", str(out))
        journal = emulator.stop()
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    assert result["ticks"] + result["overruns"] == 400  # settle 0.5 s, walk 3 s, stop ramp 0.5 s at 100 Hz
    assert journal["buses"]["spine"]["packets"] > 0 and journal["buses"]["u2d2"]["packets"] > 0
    assert all(not s["torque_enabled"] for s in journal["servos"])


def test_the_two_buses_are_read_at_the_same_time(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Each bus's feedback reads, timed from inside the backend from the instruction's send to the
    reply's end: the spine's read begins before the legs' read has ended, on every tick, and all of
    it happens in the control thread."""
    spans: dict[str, list[tuple[float, float]]] = {bus: [] for bus in BUSES}
    sent: dict[str, float] = {}
    threads: set[int] = set()

    def sending(method):  # type: ignore[no-untyped-def]
        def call(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            sent[self.name] = time.monotonic()
            threads.add(threading.get_ident())
            return method(self, *args, **kwargs)

        return call

    def receiving(method):  # type: ignore[no-untyped-def]
        def call(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            try:
                return method(self, *args, **kwargs)
            finally:
                spans[self.name].append((sent[self.name], time.monotonic()))
                threads.add(threading.get_ident())

        return call

    for name in ("send_sync_read2", "send_read"):
        monkeypatch.setattr(DxlBus, name, sending(getattr(DxlBus, name)))
    for name in ("receive_sync_read2", "receive_read"):
        monkeypatch.setattr(DxlBus, name, receiving(getattr(DxlBus, name)))
    process, config = emulated(tmp_path, "--static")
    with process as emulator:
        calibration = load_calibration(config)
        backend = DynamixelBackend(calibration)
        backend.open()
        backend.enable_torque()
        for bus in spans.values():
            bus.clear()  # the ticks are what counts, not the reads of arming
        goal = JointCommand(np.zeros(len(calibration.robot.joints)))
        for _ in range(50):
            backend.read()
            backend.write(goal)
        backend.close()
        emulator.stop()
    legs, spine = spans["u2d2"], spans["spine"]
    assert len(legs) >= 50 and len(spine) >= 50
    overlapping = sum(any(a0 < b1 and b0 < a1 for b0, b1 in spine) for a0, a1 in legs)
    assert overlapping >= 45, f"only {overlapping} of {len(legs)} legs reads overlapped a spine read"
    assert threads == {threading.get_ident()}, "a bus was read outside the control thread"
