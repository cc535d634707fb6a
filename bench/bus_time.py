"""Bus time per tick on the dynamixel backend against the pty emulator, beside the bus plan's figure.

The backend's ``read()`` + ``write()`` run back to back (no wait between ticks), so each tick's time
is everything one tick costs the bus: its own transactions and the previous tick's writes still on
the wire when its Sync Read goes out. The theoretical figure is the bus plan (docs/architecture.md):
227 bytes on the wire at 1 Mbps (2.27 ms) plus one 1 ms latency-timer wait per read transaction; a
health tick carries 34 bytes more. Effects: the emulator of the revision before issue 8 (it slept to
each reply's time and woke late) behind this tree's host, and the whole revision before, as recorded
(``bench/baselines.json``) or, with ``--against REV``, measured side by side in the same run.
Run: ``python -m bench.bus_time [--quick] [--against REV]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bench.common import Effect, Row, Section, before, main
from bench.hil import BUS_BYTES, HEALTH_EXTRA_BYTES, HERE, emulated_bus, plan_ms, tick_times
from salamander_rt.runtime.realtime import cpu_wakeup_latency_limited

GOAL_RATIO = 1.2
GOAL_TWO_BUSES = 0.65


def back_to_back(host: Path, emulator: Path, ticks: int, two_buses: bool = False) -> dict[str, Any]:
    with emulated_bus(emulator, two_buses=two_buses) as bus:
        return tick_times(host, bus, ticks, 0.0)


def split_ms(results: list[dict[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """Tick times (ms) of plain ticks and of health ticks, over all rounds."""
    ms = np.concatenate([np.asarray(r["times_s"]) * 1000 for r in results])
    health = np.concatenate([np.asarray(r["health"], dtype=bool) for r in results])
    return ms[~health], ms[health]


def p50_ms(results: list[dict[str, Any]]) -> float:
    """Median plain-tick time (ms): the median of each round's median."""
    return float(np.median([np.percentile(split_ms([r])[0], 50) for r in results]))


def measure(quick: bool) -> Section:
    with cpu_wakeup_latency_limited(0):  # the recommended host setting; PM QoS is system-wide
        return _measure(quick)


def _measure(quick: bool) -> Section:
    ticks, rounds = (300, 1) if quick else (800, 1)
    section = Section("HIL bus time per tick")
    plain_plan, health_plan = plan_ms(), plan_ms(HEALTH_EXTRA_BYTES)
    now: list[dict[str, Any]] = []
    two: list[dict[str, Any]] = []
    old_emulator: list[dict[str, Any]] = []
    old: list[dict[str, Any]] = []
    with before() as off:
        for _ in range(rounds):  # alternating, so the machine's load changes hit all of them alike
            now.append(back_to_back(HERE, HERE, ticks))
            two.append(back_to_back(HERE, HERE, ticks, two_buses=True))
            if off.tree is not None:
                old_emulator.append(back_to_back(HERE, off.tree, ticks))
                old.append(back_to_back(off.tree, off.tree, ticks))
    plain, health = split_ms(now)
    p50, p99 = p50_ms(now), float(np.percentile(plain, 99))
    section.rows.append(
        Row(
            "HIL tick time p50, back to back (p99)",
            f"{p50:.2f} ms ({p99:.2f} ms)",
            f"{plain_plan:.2f} ms bus plan",
            f"{p50 / plain_plan:.2f} ({p99 / plain_plan:.2f})",
            f"<= {GOAL_RATIO} x",
            p50 / plain_plan <= GOAL_RATIO,
            f"{len(plain)} plain ticks; what is above the plan is the pty's kernel hops and the host's Python",
        )
    )
    two_p50 = p50_ms(two)
    plan_floor = plan_ms(bus="legs") / plain_plan
    section.rows.append(
        Row(
            "HIL tick time p50, two buses read in parallel (legs | spine), back to back",
            f"{two_p50:.2f} ms",
            f"one bus, same run: {p50:.2f} ms",
            f"{two_p50 / p50:.2f}",
            f"<= {GOAL_TWO_BUSES} x the one-bus tick",
            two_p50 / p50 <= GOAL_TWO_BUSES,
            f"plan per bus: legs {plan_ms(bus='legs'):.2f} ms, spine {plan_ms(bus='spine'):.2f} ms — a tick costs "
            "the slower bus; the control thread sends both buses' reads, then takes each reply as it is due "
            f"(backends/dynamixel/overlap.py); the plans' own ratio, legs over one bus, is {plan_floor:.3f}: with "
            f"this split no host reaches {GOAL_TWO_BUSES} x (the legs' {BUS_BYTES['legs']} bytes and one "
            f"latency-timer wait are {plan_ms(bus='legs'):.2f} ms of the one bus's {plain_plan:.2f})",
        )
    )
    if len(health):
        h50, h99 = np.percentile(health, [50, 99])
        section.rows.append(
            Row(
                "HIL health tick time p50 (p99)",
                f"{h50:.2f} ms ({h99:.2f} ms)",
                f"{health_plan:.2f} ms bus plan + 34 B",
                f"{h50 / health_plan:.2f} ({h99 / health_plan:.2f})",
                f"<= {GOAL_RATIO} x",
                h50 / health_plan <= GOAL_RATIO,
                f"{len(health)} ticks whose reads ran on to voltage and temperature (every servo at once)",
            )
        )
    if off.tree is not None:
        emulator_p50, old_p50 = p50_ms(old_emulator), p50_ms(old)
    else:
        emulator_p50, old_p50 = off.figures["hil_old_emulator_tick_p50_ms"], off.figures["hil_tick_p50_ms"]
    section.effects += [
        Effect(
            "emulator: absolute deadlines, last 200 µs spun (replies at their wire-model time)",
            "tick time p50, this host",
            f"{emulator_p50:.2f} ms",
            f"{p50:.2f} ms",
            f"{p50 - emulator_p50:+.2f} ms per tick",
            f"off = the emulator of {off.label()}",
        ),
        Effect(
            "all HIL-rate changes (emulator, host path, health fold)",
            "tick time p50",
            f"{old_p50:.2f} ms",
            f"{p50:.2f} ms",
            f"{p50 - old_p50:+.2f} ms per tick",
            f"off = {off.label()} (its health poll never ran: the read budget never had room)",
        ),
    ]
    retries = sum(r["stats"]["retries"] for r in now)
    failed = sum(r["stats"]["failed_transactions"] for r in now)
    section.notes.append(
        f"{rounds} round(s) of {ticks} ticks per configuration, alternating; p50 = median of the rounds' "
        f"medians, p99 over all ticks; this tree: {retries} retries, {failed} failed transactions (arming's pings "
        "included)"
    )
    return section


if __name__ == "__main__":
    main(measure, "HIL bus time per tick")
