"""The highest control rate the real loop keeps with zero overruns in HIL, beside the bus plan's limit.

``salamander-rt run --backend dynamixel`` (the real ``ControlLoop``, the real SDK, a real pty) walks
against ``salamander-rt emulate --static`` at each rate of an ascending sweep, with a copy of
``calibration/`` whose ``control_rate_hz`` is changed; the sweep stops after two rates in a row with
overruns in more than 1 % of the ticks. The bus-limited rate is one tick of the bus plan (227 bytes
at 1 Mbps + 2 × 1 ms latency timer). Effect: the host of the revision before issue 8 at 200 Hz on
this emulator — its overruns, and how often the emulator saw voltage and temperature read — as
recorded (``bench/baselines.json``) or, with ``--against REV``, measured in the same run.
Run: ``python -m bench.max_rate [--quick] [--against REV]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bench.common import Effect, Row, Section, before, main, median, revision_tree
from bench.hil import HERE, emulated_bus, plan_ms, run_loop, steal_ms
from salamander_rt.runtime.realtime import cpu_wakeup_latency_limited

GOAL_HZ = 200.0
FULL_RATES = (175.0, 200.0, 215.0, 230.0)
QUICK_RATES = (200.0,)
GOAL_TWO_BUSES_HZ = 250.0
FULL_RATES_TWO_BUSES = (200.0, 250.0, 275.0, 300.0, 330.0)
QUICK_RATES_TWO_BUSES = (250.0,)
THREAD_PER_BUS = "593ab19"
"""The last revision whose backend read a second bus from a thread of its own (the effect's "off")."""
THREAD_ROUNDS = {True: 1, False: 2}
SYSTEMATIC = 0.01
"""Overruns in more than this share of ticks: the rate does not fit (below it they are the machine's
scheduling stalls, which hit every rate alike)."""


def run_at(host: Path, rate_hz: float, walk_s: float, two_buses: bool = False) -> dict[str, Any]:
    """One run of ``host``'s loop at ``rate_hz`` against this tree's emulator (it counts the reads that
    covered Present Temperature, whichever host asked); the run's result with the emulator journal."""
    with emulated_bus(HERE, two_buses=two_buses) as bus:
        stolen = steal_ms()
        result = run_loop(host, bus, rate_hz, walk_s)
        result["steal_ms"] = steal_ms() - stolen
    result["journal"] = bus.journal
    return result


def sweep(rates: tuple[float, ...], walk_s: float, two_buses: bool = False) -> dict[float, dict[str, Any]]:
    """Runs at each rate, ascending, until two in a row overrun systematically."""
    results: dict[float, dict[str, Any]] = {}
    misfits = 0
    for rate in rates:
        results[rate] = run_at(HERE, rate, walk_s, two_buses)
        misfits = misfits + 1 if overrun_share(results[rate]) > SYSTEMATIC else 0
        if misfits == 2:
            break
    return results


def overrun_share(result: dict[str, Any]) -> float:
    return float(result["overruns"]) / max(1, int(result["ticks"]) + int(result["overruns"]))


def health_reads_per_s(result: dict[str, Any]) -> float:
    """How often each servo's voltage and temperature were read, per second of the run (mean over servos)."""
    servos = result["journal"]["servos"]
    return float(sum(s["temperature_reads"] for s in servos)) / len(servos) / float(result["wall_time_s"])


def tail_rate(results: dict[float, dict[str, Any]]) -> str:
    """The rate whose period the p99.9 tick of the fastest run still fits (what one stall in 1000 allows)."""
    rate, result = max(results.items())
    p999_ms = float(result["compute_p999_us"]) / 1000.0
    return f"p99.9 tick at {rate:g} Hz {p999_ms:.2f} ms, so {1000.0 / p999_ms:.0f} Hz fits 999 ticks in 1000"


def describe(rate: float, result: dict[str, Any]) -> str:
    overruns = f"{result['overruns']} overruns in {result['ticks']} ticks ({overrun_share(result):.1%})"
    return f"{rate:g} Hz: {overruns}, VM steal {result['steal_ms']:.0f} ms"


def measure(quick: bool) -> Section:
    with cpu_wakeup_latency_limited(0):  # the recommended host setting; PM QoS is system-wide
        return _measure(quick)


def _measure(quick: bool) -> Section:
    walk_s = 3.0 if quick else 12.0
    rates = QUICK_RATES if quick else FULL_RATES
    section = Section("HIL maximum control rate")
    results = sweep(rates, walk_s)
    with before() as off:
        if off.tree is not None:
            old = run_at(off.tree, GOAL_HZ, walk_s)
            old_share, old_health = overrun_share(old), health_reads_per_s(old)
        else:
            old_share = off.figures["hil_overrun_share_200hz"]
            old_health = off.figures["hil_health_reads_per_servo_per_s_200hz"]
    clean = [rate for rate, result in results.items() if result["overruns"] == 0 and result["exit_code"] == 0]
    best = max(clean, default=0.0)
    limit_hz = 1000.0 / plan_ms()
    sweep_text = "; ".join(describe(rate, result) for rate, result in results.items())
    section.rows.append(
        Row(
            "highest control rate with zero overruns in HIL",
            f"{best:g} Hz" if best else "none of the sweep",
            f"{limit_hz:.0f} Hz bus-limited",
            f"{best / limit_hz:.2f}",
            f">= {GOAL_HZ:g} Hz",
            best >= GOAL_HZ,
            f"{walk_s:g} s walking per rate; {sweep_text}; {tail_rate(results)}",
        )
    )
    two = sweep(QUICK_RATES_TWO_BUSES if quick else FULL_RATES_TWO_BUSES, walk_s, two_buses=True)
    two_clean = [rate for rate, result in two.items() if result["overruns"] == 0 and result["exit_code"] == 0]
    two_best = max(two_clean, default=0.0)
    two_limit_hz = 1000.0 / max(plan_ms(bus="legs"), plan_ms(bus="spine"))
    section.rows.append(
        Row(
            "highest control rate with zero overruns in HIL, two buses (legs | spine in parallel)",
            f"{two_best:g} Hz" if two_best else "none of the sweep",
            f"{two_limit_hz:.0f} Hz bus-limited (the legs' bus); one bus above: {best:g} Hz",
            f"{two_best / two_limit_hz:.2f}",
            f">= {GOAL_TWO_BUSES_HZ:g} Hz",
            two_best >= GOAL_TWO_BUSES_HZ,
            f"{walk_s:g} s walking per rate; "
            + "; ".join(describe(rate, result) for rate, result in two.items())
            + f"; {tail_rate(two)}",
        )
    )
    section.effects.append(thread_versus_overlap(walk_s, THREAD_ROUNDS[quick]))
    now = results.get(GOAL_HZ) or run_at(HERE, GOAL_HZ, walk_s)
    section.effects.append(
        Effect(
            "HIL-rate changes (emulator timing, host path, health fold)",
            f"overruns at {GOAL_HZ:g} Hz; voltage/temperature reads per servo per s",
            f"{old_share:.1%} of ticks overrun; {old_health:.1f}/s",
            f"{overrun_share(now):.1%} of ticks overrun; {health_reads_per_s(now):.1f}/s",
            f"{(overrun_share(now) - old_share) * 100:+.1f} points; health read at {GOAL_HZ:g} Hz",
            f"off = the host of {off.label()}; {walk_s:g} s walking each (reads at arming count too)",
        )
    )
    section.notes.append(
        "an overrun is a tick that ended after the next deadline (ControlLoop's count); the emulator runs "
        "at SCHED_FIFO 20, the loop at 10, on a 2-core machine shared with other work"
    )
    return section


def thread_versus_overlap(walk_s: float, rounds: int) -> Effect:
    """Two buses at the two-bus goal rate: this host against the host of :data:`THREAD_PER_BUS`, runs
    alternating (the revision's files come from this checkout's git history)."""
    change = "two buses read from the control thread alone (vs a thread per extra bus)"
    figure = f"{GOAL_TWO_BUSES_HZ:g} Hz on two buses: overruns; tick p50 / p99"
    runs: dict[str, list[dict[str, Any]]] = {"off": [], "on": []}
    try:
        with revision_tree(THREAD_PER_BUS) as old:
            for _ in range(rounds):
                runs["off"].append(run_at(old, GOAL_TWO_BUSES_HZ, walk_s, two_buses=True))
                runs["on"].append(run_at(HERE, GOAL_TWO_BUSES_HZ, walk_s, two_buses=True))
    except RuntimeError as exc:  # no git history (an unpacked tarball)
        return Effect(change, figure, "—", "—", "not measured", str(exc))

    def summary(side: str) -> tuple[float, str]:
        share = sum(overrun_share(r) for r in runs[side]) / len(runs[side])
        p50 = median([float(r["compute_p50_us"]) / 1000 for r in runs[side]])
        p99 = median([float(r["compute_p99_us"]) / 1000 for r in runs[side]])
        return share, f"{share:.2%} of ticks overrun; {p50:.2f} / {p99:.2f} ms"

    (off_share, off_text), (on_share, on_text) = summary("off"), summary("on")
    steal = sum(float(r["steal_ms"]) for side in runs.values() for r in side)
    return Effect(
        change,
        figure,
        off_text,
        on_text,
        f"{(on_share - off_share) * 100:+.2f} points",
        f"off = the host of {THREAD_PER_BUS}; {rounds} alternating pair(s) of {walk_s:g} s walks on this tree's "
        f"emulator (mean share, median p50/p99 of the runs); VM steal {steal:.0f} ms over all of them",
    )


if __name__ == "__main__":
    main(measure, "HIL maximum control rate")
