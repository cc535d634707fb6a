"""``log info``: what is in a run's MCAP (the command-line layer: it prints)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from salamander_rt.cli.common import Subparsers
    from salamander_rt.record.inspect import LogReport, SetReport


def register(sub: Subparsers) -> None:
    log_cmd = sub.add_parser("log", help="inspect MCAP logs")
    log_sub = log_cmd.add_subparsers(dest="log_command", required=True)
    info = log_sub.add_parser("info", help="duration, topics, rates, drops, gaps, finished or not")
    info.add_argument("files", type=Path, nargs="+", metavar="FILE", help="one MCAP, or every file of a rotated set")
    log_cmd.set_defaults(func=cmd_log)


def cmd_log(args: argparse.Namespace) -> int:
    from salamander_rt.record.inspect import inspect_set

    result = inspect_set(args.files)
    for report in result.files:
        print_report(report)
    if len(result.files) > 1 or result.offered_ticks is not None:
        print_set(result)
    return 0


def print_set(result: SetReport) -> None:
    run_id = result.files[0].run_id or "(no log_set metadata)"
    print(f"set of {len(result.files)} file(s), run {run_id}: {result.ticks} ticks")
    unfinished = [r.path.name for r in result.files if not r.finished]
    print(f"  files not finished: {', '.join(unfinished) if unfinished else 'none'}")
    print(f"  ticks written in two files: {result.duplicates}")
    missing = ", ".join(str(m) for m in result.missing_sequences) or "none"
    print(f"  sequence numbers missing (pruned or not given): {missing}")
    if result.offered_ticks is None:
        print("  ticks offered by the run: unknown (the last file has no set summary: not finished, or not the last)")
    else:
        verdict = "every tick accounted for once" if result.accounted else "NOT accounted for"
        print(
            f"  ticks offered by the run {result.offered_ticks} = {result.ticks} written + {result.dropped_ticks} "
            f"dropped: {verdict}"
        )


def print_report(report: LogReport) -> None:
    state = "finished" if report.finished else "NOT finished (crash?) - recovered by a streaming read"
    print(f"{report.path}: {state}")
    print(f"  duration {report.duration_s:.2f} s, {report.messages} messages, {report.dropped} dropped records")
    if report.implausible_times:
        print(f"  {report.implausible_times} damaged messages skipped (a log time past the year 2262)")
    print(f"  {'topic':<24}{'type':<38}{'count':>8}{'rate Hz':>9}{'max gap s':>11}")
    for t in report.topics:
        print(f"  {t.topic:<24}{t.datatype:<38}{t.count:>8}{t.rate_hz:>9.1f}{t.max_gap_s:>11.3f}")
    print(f"  /joint_states gaps longer than 2 periods: {report.gaps}")
    if not report.finished:
        print(f"  a recovery read got {report.messages} messages up to {report.duration_s:.2f} s")
