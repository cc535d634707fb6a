"""How long ``salamander-rt replay`` takes to turn a 10-minute 100 Hz log into an ``.rrd`` (goal ≤ 10 s),
split into reading the MCAP and building the recording. The log is made first by a lock-step sim run
(not timed), or given with ``--log``. Run: ``.venv/bin/python bench/replay_speed.py [--minutes M] [--log FILE]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from salamander_rt.record.reader import read_series
from salamander_rt.viz.recording import Sink
from salamander_rt.viz.replay import replay

GOAL_S = 10.0
CLI = str(Path(sys.executable).with_name("salamander-rt"))


def make_log(folder: Path, minutes: float) -> Path:
    cmd = [CLI, "run", "--backend", "sim", "--spine", "sine", "--duration", str(60 * minutes), "--log", str(folder)]
    subprocess.run(cmd, check=True, capture_output=True)
    [path] = folder.glob("*.mcap")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the walk to log (default 10)")
    parser.add_argument("--log", type=Path, default=None, metavar="FILE", help="replay this MCAP instead")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.log is None:
            print(f"logging a {args.minutes:g}-minute lock-step walk first (not timed) ...", flush=True)
        path = args.log or make_log(folder, args.minutes)
        started = time.perf_counter()
        read_series(path)
        read_s = time.perf_counter() - started
        out = folder / "replay.rrd"
        started = time.perf_counter()
        summary = replay(path, Sink("save", str(out)))
        total_s = time.perf_counter() - started
        size_mb = out.stat().st_size / 1e6
        mcap_mb = path.stat().st_size / 1e6  # inside the block: the temporary folder goes with it
    print(f"{path.name}: {summary.ticks} ticks ({summary.duration_s:.0f} s), {mcap_mb:.1f} MB MCAP")
    print(f"  read the MCAP into arrays  {read_s:6.2f} s")
    print(f"  whole replay to .rrd       {total_s:6.2f} s   ({size_mb:.1f} MB)")
    ratio, speed = GOAL_S / total_s, summary.duration_s / total_s
    print(f"  goal {GOAL_S:g} s: {ratio:.1f}× faster than the goal; {speed:.0f}× real time")


if __name__ == "__main__":
    main()
