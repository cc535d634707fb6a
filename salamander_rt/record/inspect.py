"""``salamander-rt log info``: what an MCAP file holds, finished or not.

A finished file is read through its summary; an unfinished one (the process was killed) with a
non-seeking streaming read that recovers every message up to the last complete chunk.

A rotated daemon log is a set of files (:mod:`salamander_rt.record.rotation`); :func:`inspect_set`
takes any number of them, groups them by the ``log_set`` metadata's run id, orders them by sequence
number and says whether every tick is there once: the ``/joint_states`` count of every file, log
times that appear in two files, sequence numbers missing (pruned, or never written), and the ticks
the run offered against those written and those dropped (the last file's ``set_*`` summary).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from salamander_rt.core.errors import SalamanderError


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    datatype: str
    count: int
    rate_hz: float
    max_gap_s: float


LATEST_LOG_TIME_NS = int(np.iinfo(np.int64).max)
"""MCAP stores log times as uint64 ns; one past this (after the year 2262) is a damaged record, and
would not fit the int64 arrays the report computes with."""


@dataclass
class LogReport:
    finished: bool
    path: Path = Path()
    duration_s: float = 0.0
    messages: int = 0
    dropped: int = 0
    gaps: int = 0
    topics: list[TopicInfo] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    tick_times: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Log times (ns) of every ``/joint_states`` message, sorted."""
    implausible_times: int = 0
    """Messages skipped because their log time is past :data:`LATEST_LOG_TIME_NS`: damaged records."""

    @property
    def ticks(self) -> int:
        return int(self.tick_times.size)

    @property
    def sequence(self) -> int | None:
        text = self.metadata.get("log_set", {}).get("sequence")
        return int(text) if text is not None else None

    @property
    def run_id(self) -> str:
        return self.metadata.get("log_set", {}).get("run_id", "")


@dataclass
class SetReport:
    """A rotated log (or one file) as one run."""

    files: list[LogReport]
    ticks: int
    """``/joint_states`` messages over every file."""
    duplicates: int
    """Log times that appear in more than one file (0: no tick was written twice)."""
    missing_sequences: list[int]
    """Sequence numbers between the first and the last that no file given has."""
    offered_ticks: int | None = None
    """Ticks the run handed to the log (the last file's summary), if it finished."""
    dropped_ticks: int | None = None
    """Of those, dropped on the way (pipe full, disk full), from the same summary."""

    @property
    def accounted(self) -> bool | None:
        """Every offered tick is in a file or counted as dropped, once (``None``: not known)."""
        if self.offered_ticks is None or self.dropped_ticks is None:
            return None
        return self.ticks + self.dropped_ticks == self.offered_ticks and self.duplicates == 0


def _finished(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            return make_reader(f).get_summary() is not None
    except (McapError, ValueError, OSError, EOFError, Exception):
        return False


def inspect_log(path: Path) -> LogReport:
    """Counts, rates and gaps per topic; the recorder's drop count from the run summary."""
    if not path.is_file():
        raise SalamanderError(f"{path}: no such file")
    report = LogReport(finished=_finished(path), path=path)
    times: dict[str, list[int]] = {}
    types: dict[str, str] = {}
    with path.open("rb") as f:
        reader = NonSeekingReader(f)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                if message.log_time > LATEST_LOG_TIME_NS:  # a damaged record (MCAP's uint64), not a time
                    report.implausible_times += 1
                    continue
                times.setdefault(channel.topic, []).append(message.log_time)
                types[channel.topic] = schema.name if schema else ""
        except Exception:
            pass
    with path.open("rb") as f:
        try:
            for record in NonSeekingReader(f).iter_metadata():
                report.metadata[record.name] = dict(record.metadata)
        except Exception:
            pass
    report.dropped = int(report.metadata.get("run_summary", {}).get("dropped_records", 0))
    report.tick_times = np.sort(np.asarray(times.get("/joint_states", []), dtype=np.int64))
    all_times = [t for ts in times.values() for t in ts]
    if all_times:
        report.duration_s = (max(all_times) - min(all_times)) / 1e9
    for topic in sorted(times):
        stamps = np.sort(np.asarray(times[topic], dtype=np.int64))
        span = (stamps[-1] - stamps[0]) / 1e9 if stamps.size > 1 else 0.0
        gaps = np.diff(stamps) / 1e9 if stamps.size > 1 else np.zeros(1)
        report.topics.append(
            TopicInfo(
                topic, types[topic], int(stamps.size), (stamps.size - 1) / span if span else 0.0, float(gaps.max())
            )
        )
        if topic == "/joint_states" and stamps.size > 2:
            period = float(np.median(gaps))
            report.gaps = int(np.sum(gaps > 2 * period))
    report.messages = sum(t.count for t in report.topics)
    return report


def inspect_set(paths: list[Path]) -> SetReport:
    """The files of one rotated run (any order); files of different runs are an error."""
    reports = [inspect_log(path) for path in paths]
    runs = {r.run_id for r in reports}
    if len(runs) > 1:
        raise SalamanderError(
            f"these files belong to {len(runs)} different runs (log_set run_id); give the files of one run"
        )
    reports.sort(key=lambda r: (r.sequence if r.sequence is not None else -1, str(r.path)))
    every = np.concatenate([r.tick_times for r in reports]) if reports else np.zeros(0, dtype=np.int64)
    duplicates = int(every.size - np.unique(every).size)
    sequences = [r.sequence for r in reports if r.sequence is not None]
    missing = sorted(set(range(min(sequences), max(sequences) + 1)) - set(sequences)) if sequences else []
    report = SetReport(reports, int(every.size), duplicates, missing)
    last = reports[-1].metadata.get("run_summary", {}) if reports else {}
    if "offered_ticks" in last and "set_dropped_ticks" in last:
        report.offered_ticks = int(last["offered_ticks"])
        report.dropped_ticks = int(last["set_dropped_ticks"]) + int(last.get("pipe_dropped_ticks", 0))
    return report
