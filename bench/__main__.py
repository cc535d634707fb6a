"""``make bench`` / ``make bench-quick``: every benchmark, one table, ``bench/results.md``.

``python -m bench [--quick] [--out FILE] [--only NAME,…]``. Each module in :data:`MODULES` returns a
:class:`bench.common.Section`; the figures table and the optimisations table are printed and, with
``--out``, written as Markdown with the machine, the versions and the date. The daemon-memory run goes
on beside the HIL lateness run (both are long and the daemon barely loads the machine). A module that
fails is reported as a missed row with its error and the exit status is 1; missed goals are not
errors (the row says by how much). The before/after effects against older revisions take the figures
recorded for them (``bench/baselines.json``); the bench measures only the tree it runs from.
``--quick`` (every benchmark with short runs, rougher figures) takes about 7 min on the 2-core VM when
it is quiet: 6.7 min on 2026-12-22 at a load under 1, just before the bench was folded; the folded
suite used the same CPU time (6.4–6.6 min against 6.4) in two runs that day which, at a load of 4–5
from other work, took 10.5 and 13.6 min.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

from bench.common import Row, Section
from salamander_rt.record.spec import VERSIONED

MODULES = (
    "sim_speed",
    "tick_compute",
    "policy_inference",
    "bus_time",
    "max_rate",
    "host_cpu",
    "mcap_writer",
    "replay_speed",
    "loop_effects",
    "control_socket",
    "ray_speedup",
    "identify_fit",
    "twin_fit",
    "plant_speed",
    "emulator_lateness",
    "hil_lateness",
)
NOTES = Path(__file__).with_name("notes.md")
"""Hand-written: what each change bought and why a row misses; appended to every results file."""
BESIDE = {"hil_lateness": "daemon_memory"}
"""Modules measured while another runs: the value runs beside the key."""


STDERR_LINES = 30
"""How much of a failed command's stderr a failed row keeps (its last lines: the error is at the end)."""


def failed(name: str, exc: BaseException) -> Section:
    """A missed row; a failed command's stderr goes with it (printed, and its last lines in the notes),
    so an intermittent fault on a long run is not lost with the captured output."""
    traceback.print_exc()
    notes = []
    output = getattr(exc, "stderr", None) if isinstance(exc, subprocess.CalledProcessError) else None
    if output:
        text = output if isinstance(output, str) else output.decode(errors="replace")
        print(text, file=sys.stderr)
        tail = text.strip().splitlines()[-STDERR_LINES:]
        notes.append("stderr of the failed command (last lines): " + " ⏎ ".join(line.strip() for line in tail))
    row = Row(name, "failed", "—", "—", "—", False, f"{type(exc).__name__}: {exc}")
    return Section(name, rows=[row], notes=notes)


def run_module(name: str, quick: bool) -> Section:
    started = time.perf_counter()
    try:
        section: Section = importlib.import_module(f"bench.{name}").measure(quick)
    except Exception as exc:  # one broken benchmark must not hide the others
        section = failed(name, exc)
    section.seconds = time.perf_counter() - started
    return section


def run_with_daemon_memory(name: str, quick: bool) -> list[Section]:
    """``name`` measured while the walking daemon's memory is sampled."""
    from bench.daemon_memory import WalkingDaemon

    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        daemon = WalkingDaemon(Path(tmp))
        try:
            daemon.__enter__()
        except Exception as exc:
            daemon.process.kill()
            return [run_module(name, quick), failed("daemon memory", exc)]
        try:
            main_section = run_module(name, quick)
        finally:
            daemon.__exit__(None, None, None)
    memory = Section("daemon memory", rows=[daemon.row()], notes=[f"sampled beside {main_section.name}"])
    memory.seconds = time.perf_counter() - started
    return [main_section, memory]


def machine() -> list[tuple[str, str]]:
    cpuinfo = Path("/proc/cpuinfo").read_text().splitlines()
    cpu = next((line.split(":", 1)[1].strip() for line in cpuinfo if "model name" in line), platform.processor())
    meminfo = Path("/proc/meminfo").read_text().splitlines()
    memory_kb = next(int(line.split()[1]) for line in meminfo if "MemTotal" in line)
    idle = Path("/sys/devices/system/cpu/cpuidle/current_driver")
    from importlib.metadata import PackageNotFoundError, version

    versions = []
    for package in ("salamander-rt", *VERSIONED):
        try:
            versions.append(f"{package} {version(package)}")
        except PackageNotFoundError:
            versions.append(f"{package} (not installed)")
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], capture_output=True, text=True).stdout.strip()
    return [
        ("date", dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")),
        ("commit", commit or "unknown"),
        ("CPU", f"{cpu}, {os.cpu_count()} cores (cpuidle: {idle.read_text().strip() if idle.exists() else 'n/a'})"),
        ("memory", f"{memory_kb / 2**20:.0f} GiB"),
        ("kernel", f"{platform.system()} {platform.release()}"),
        ("python", platform.python_version()),
        ("versions", ", ".join(versions)),
    ]


def cell(text: str) -> str:
    return text.replace("|", "\\|")


def tables(sections: list[Section]) -> list[str]:
    lines = ["| figure | measured | against (same run) | ratio | goal | met |", "|---|---|---|---|---|---|"]
    for section in sections:
        for row in section.rows:
            met = "yes" if row.met else f"**no** — {row.note}" if row.note else "**no**"
            note = f" ({row.note})" if row.met and row.note else ""
            cells = (row.figure, row.value + note, row.baseline, row.ratio, row.goal, met)
            lines.append("| " + " | ".join(cell(c) for c in cells) + " |")
    effects = [effect for section in sections for effect in section.effects]
    if effects:
        lines += ["", "| optimisation | figure | off | on | what it bought |", "|---|---|---|---|---|"]
        for e in effects:
            bought = f"{e.effect}; {e.note}" if e.note else e.effect
            lines.append("| " + " | ".join(cell(c) for c in (e.change, e.figure, e.off, e.on, bought)) + " |")
    notes = [f"- {section.name}: {note}" for section in sections for note in section.notes]
    return lines + (["", *notes] if notes else [])


def report(sections: list[Section], quick: bool, total_s: float, command: str | None = None) -> str:
    """The Markdown report; ``command`` is what regenerates it (default: the whole suite's make target)."""
    command = command or ("make bench-quick" if quick else "make bench")
    title = f"# Benchmark results ({command}{': short runs, rough figures' if quick else ''})"
    head = [title, "", f"Total {total_s / 60:.1f} min. Regenerate with `{command}`.", ""]
    head += [f"- **{key}**: {value}" for key, value in machine()]
    timings = ", ".join(f"{s.name} {s.seconds:.0f} s" for s in sections)
    body = [*head, "", *tables(sections), "", f"Time per benchmark: {timings}.", ""]
    if NOTES.exists():
        body += ["", NOTES.read_text(encoding="utf-8").strip(), ""]
    return "\n".join(body)


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs: the whole suite in about 7 min")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE", help="write the results as Markdown")
    parser.add_argument("--only", default=None, metavar="NAME,...", help=f"a subset of {', '.join(MODULES)}")
    args = parser.parse_args()
    names = MODULES if args.only is None else tuple(args.only.split(","))
    unknown = sorted(set(names) - set(MODULES) - set(BESIDE.values()))
    if unknown:
        parser.error(f"--only: unknown benchmark(s) {', '.join(unknown)}; choose from {', '.join(MODULES)}")
    started = time.perf_counter()
    sections: list[Section] = []
    for name in names:
        print(f"[bench] {name} ...", file=sys.stderr, flush=True)
        if name in BESIDE:
            sections += run_with_daemon_memory(name, args.quick)
        else:
            sections.append(run_module(name, args.quick))
    command = None
    if args.only is not None:  # a subset: the file says so, and how to regenerate just it
        out = f" --out {args.out}" if args.out is not None else ""
        command = f"python -m bench{' --quick' if args.quick else ''} --only {args.only}{out}"
    text = report(sections, args.quick, time.perf_counter() - started, command)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
    failed = [row.figure for s in sections for row in s.rows if row.value == "failed"]
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
