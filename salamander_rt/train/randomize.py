"""Domain randomisation: every training episode walks a twin drawn from ranges of the twin parameters
(:mod:`salamander_rt.config.variation`), and sees the torso through noisy, sometimes absent mocap.

``train spine --randomize PRESET|FILE``:

- ``identified`` (the default of a bare ``--randomize``): the ranges come from the calibration's own
  uncertainty — each servo number with an identified ``std`` (``identify servo``) varies by ±2 std (at
  least ±5 %), a number without one (a datasheet value) by ±15 %; mass ±10 %, foot friction ±20 %,
  latency +0–10 ms; every twin parameter ``identify twin`` fitted (``[fit.std]`` of ``twin.toml``)
  by ±2 of its std instead, and at least ±5 % (latency ±2 ms, a mocap offset ±5 mm): a fit of one
  run (or ``--no-jackknife``) has only the Jacobian's std, far smaller than what separates two fits
  of the same robot;
- ``wide``: spans the datasheet servos and the published weak XL-320 (stall down to half, duty gain
  down to a quarter, armature up to 2.5 ×, friction up to 7 ×), mass ±25 %, foot friction 0.4–1.0 and
  latency 0–30 ms — for a policy that must hold on a robot nobody has identified yet;
- a TOML file: ``[ranges]`` ``name = [low, high]`` for any twin parameter, and ``[mocap]`` ``noise_m``,
  ``noise_rad``, ``dropout``, ``dropout_s``; ``base = "wide"`` (or ``"identified"``) starts from a
  preset, which ``[ranges]`` and ``[mocap]`` then override; and any number of ``[[focus]]`` tables
  (``name``, ``share``, ``[focus.ranges]``): that share of the episodes draws the focus's parameters
  from its narrower ranges instead — a corner of the ranges that matters, such as a robot whose servos
  are weak in every number at once, which independent draws almost never produce together
  (``calibration/randomize/weak-corner.toml``).

Each parameter is drawn uniformly in its range (a factor log-uniformly), per episode, from the
episode's seed (so a seed's training is repeatable). Mocap: Gaussian noise on the position (``noise_m``)
and heading (``noise_rad``) of every pose the policy observes, and dropouts — each decision starts one
with probability ``dropout``, lasting up to ``dropout_s`` — during which the pose is invalid (the
observation's ``mocap/valid`` entry 0, the pose and target entries 0, exactly as on the robot when
Motive loses the body). The reward always uses the true pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from salamander_rt.config.calibration import Calibration
from salamander_rt.config.toml import Table
from salamander_rt.config.variation import SERVO_SCALES, parameter
from salamander_rt.core.errors import ConfigError
from salamander_rt.core.frames import MocapPose

PRESETS = ("identified", "wide")
STD_SPAN = 2.0
"""An identified number varies by this many of its standard deviations either way."""
MIN_RELATIVE = 0.05
MIN_SPAN = {"latency_s": 0.002, **{f"mocap_offset_{a}_m": 0.005 for a in "xyz"}}
"""The least span either way of a fitted value with no scale of its own (0 latency, 0 offset)."""
UNIDENTIFIED_RELATIVE = 0.15


@dataclass(frozen=True)
class MocapNoise:
    noise_m: float = 0.0
    noise_rad: float = 0.0
    dropout: float = 0.0
    """Probability per policy decision that a dropout starts."""
    dropout_s: float = 0.0
    """Longest dropout (each lasts uniformly 1 decision … this long)."""


Ranges = dict[str, tuple[float, float]]


@dataclass(frozen=True)
class Focus:
    """A share of the episodes that draws some parameters from narrower ranges of their own."""

    name: str
    share: float
    ranges: Ranges


@dataclass(frozen=True)
class Randomization:
    name: str
    ranges: Ranges
    mocap: MocapNoise = field(default_factory=MocapNoise)
    centre: dict[str, float] = field(default_factory=dict)
    """Each parameter's value on the calibration's own twin (factors: 1): where :meth:`at` shrinks to."""
    focus: tuple[Focus, ...] = ()

    def at(self, strength: float) -> Randomization:
        """The ranges (the focuses' too) and mocap corruption scaled by ``strength`` (0: the calibration's
        twin, clean mocap; 1: as given) — the training curriculum widens them as the policy learns."""
        if strength >= 1.0:
            return self
        s = max(0.0, strength)
        m = self.mocap
        mocap = MocapNoise(s * m.noise_m, s * m.noise_rad, s * m.dropout, m.dropout_s)
        focus = tuple(Focus(f.name, f.share, self._scaled(f.ranges, s)) for f in self.focus)
        return Randomization(self.name, self._scaled(self.ranges, s), mocap, self.centre, focus)

    def _scaled(self, ranges: Ranges, s: float) -> Ranges:
        scaled = {}
        for name, (low, high) in ranges.items():
            c = self.centre.get(name, 1.0)
            if parameter(name, "randomization").multiplies:
                scaled[name] = (c * (low / c) ** s, c * (high / c) ** s)
            else:
                scaled[name] = (c + s * (low - c), c + s * (high - c))
        return scaled

    def sample(self, rng: np.random.Generator) -> dict[str, float]:
        """One twin's parameter values (factors log-uniform, values uniform), from a focus's ranges in
        that focus's share of the draws."""
        ranges = self.ranges
        if self.focus:  # one extra draw only then, so a file without focus samples as it always has
            pick, below = rng.random(), 0.0
            for focus in self.focus:
                below += focus.share
                if pick < below:
                    ranges = {**ranges, **focus.ranges}
                    break
        values = {}
        for name, (low, high) in ranges.items():
            if parameter(name, "randomization").multiplies:
                values[name] = float(math.exp(rng.uniform(math.log(low), math.log(high))))
            else:
                values[name] = float(rng.uniform(low, high))
        return values

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "ranges": _as_lists(self.ranges),
            "mocap": vars(self.mocap).copy(),
            "focus": [{"name": f.name, "share": f.share, "ranges": _as_lists(f.ranges)} for f in self.focus],
        }


def _as_lists(ranges: Ranges) -> dict[str, list[float]]:
    return {k: list(v) for k, v in ranges.items()}


def _spans(ranges: Ranges) -> str:
    return ", ".join(f"{k} {lo:g}–{hi:g}" for k, (lo, hi) in ranges.items())


def identified(calibration: Calibration) -> Randomization:
    """Ranges from the calibration's uncertainties (see the module docstring)."""
    ranges: dict[str, tuple[float, float]] = {}
    for model, params in calibration.twin.servos.items():
        for short, number in SERVO_SCALES.items():
            known = params.servo.numbers[number]
            if known.value == 0.0:
                continue  # a term the model leaves out (no viscous friction): nothing to scale
            relative = (
                UNIDENTIFIED_RELATIVE if known.std is None else max(MIN_RELATIVE, STD_SPAN * known.std / known.value)
            )
            relative = min(relative, 0.9)
            ranges[f"{model}.{short}"] = (1.0 - relative, 1.0 + relative)
    twin = calibration.twin
    ranges["mass"] = (0.9, 1.1)
    ranges["foot_friction"] = (0.8 * twin.foot_friction, 1.2 * twin.foot_friction)
    ranges["latency_s"] = (twin.command_latency_s, twin.command_latency_s + 0.01)
    for name, std in twin.fit_std.items():  # what identify twin measured replaces the guesses
        found = parameter(name, str(twin.source), f"fit.std.{name}")
        if found.multiplies:
            relative = min(max(MIN_RELATIVE, STD_SPAN * std), 0.9)
            ranges[name] = (1.0 - relative, 1.0 + relative)
        else:
            value = found.get(twin)
            span = max(STD_SPAN * std, MIN_RELATIVE * abs(value), MIN_SPAN.get(name, 1e-6))
            ranges[name] = (max(found.lower, value - span), min(found.upper, value + span))
    return Randomization("identified", ranges, MocapNoise(0.001, 0.005, 0.01, 0.2))


def wide(calibration: Calibration) -> Randomization:
    """Datasheet servos to the published weak XL-320 and beyond (see the module docstring)."""
    twin = calibration.twin
    ranges = {
        "XL-320.stall": (0.5, 1.1),
        "XL-320.duty_gain": (0.25, 1.2),
        "XL-320.back_emf": (0.8, 1.15),
        "XL-320.armature": (0.8, 2.5),
        "XL-320.friction": (0.5, 7.0),
        "AX-12A.stall": (0.6, 1.1),
        "AX-12A.duty_gain": (0.4, 1.2),
        "AX-12A.armature": (0.8, 2.0),
        "AX-12A.friction": (0.5, 4.0),
        "mass": (0.75, 1.25),
        "foot_friction": (0.4, max(1.0, twin.foot_friction)),
        "latency_s": (0.0, 0.03),
    }
    return Randomization("wide", ranges, MocapNoise(0.001, 0.005, 0.02, 0.3))


def centres(calibration: Calibration, names: list[str]) -> dict[str, float]:
    """The calibration twin's value of each parameter (1 for a factor)."""
    return {
        n: 1.0 if parameter(n, "randomization").multiplies else parameter(n, "").get(calibration.twin) for n in names
    }


def load_randomization(text: str, calibration: Calibration) -> Randomization:
    """A preset name or a TOML file (``--randomize``), centred on the calibration's twin."""
    found = _load(text, calibration)
    names = list(dict.fromkeys([*found.ranges, *(n for f in found.focus for n in f.ranges)]))
    return Randomization(found.name, found.ranges, found.mocap, centres(calibration, names), found.focus)


def _preset(text: str, calibration: Calibration) -> Randomization | None:
    if text == "identified":
        return identified(calibration)
    if text == "wide":
        return wide(calibration)
    return None


def _load(text: str, calibration: Calibration) -> Randomization:
    preset = _preset(text, calibration)
    if preset is not None:
        return preset
    file = Path(text)
    if not file.is_file():
        raise ConfigError("--randomize", text, f"neither a preset ({', '.join(PRESETS)}) nor a file")
    root = Table.load(file)
    base = root.string("base", choices=PRESETS) if root.has("base") else ""
    start = _preset(base, calibration) or Randomization(file.stem, {})
    if not base and not root.has("ranges"):
        raise root.error("ranges", f'missing: give [ranges] or start from a preset (base = "{PRESETS[-1]}")')
    ranges = {**start.ranges, **_ranges(root.optional_table("ranges"))}
    noise = start.mocap
    if root.has("mocap"):
        mocap = root.table("mocap")
        noise = MocapNoise(
            mocap.number("noise_m", 0.0, minimum=0.0, maximum=0.1),
            mocap.number("noise_rad", 0.0, minimum=0.0, maximum=0.5),
            mocap.number("dropout", 0.0, minimum=0.0, maximum=1.0),
            mocap.number("dropout_s", 0.0, minimum=0.0, maximum=10.0),
        )
        mocap.finish()
    focus = tuple(_focus(table) for table in root.tables("focus")) if root.has("focus") else ()
    total = sum(f.share for f in focus)
    if total > 1.0:
        raise root.error("focus", f"the shares add up to {total:g}; together they can take at most 1 (every episode)")
    root.finish()
    return Randomization(file.stem, ranges, noise, focus=focus)


def _ranges(table: Table) -> Ranges:
    """``name = [low, high]`` for each twin parameter of a ``ranges`` table, each checked."""
    ranges: Ranges = {}
    for name in table.names():
        found = parameter(name, table.source, table.key(name))
        span = table.raw(name)
        if not (isinstance(span, list) and len(span) == 2 and all(isinstance(v, int | float) for v in span)):
            raise table.error(name, f"expected [low, high], got {span!r}")
        low, high = (found.check(float(v), table.source, table.key(name)) for v in span)
        if not low <= high or (found.multiplies and low <= 0.0):
            raise table.error(name, f"[{low:g}, {high:g}]: needs 0 < low ≤ high for a factor, low ≤ high else")
        ranges[name] = (low, high)
    table.finish()
    return ranges


def _focus(table: Table) -> Focus:
    name = table.string("name")
    share = table.number("share", exclusive_minimum=0.0, maximum=1.0)
    ranges = _ranges(table.table("ranges"))
    if not ranges:
        raise table.error("ranges", "empty: a focus needs at least one parameter's range")
    table.finish()
    return Focus(name, share, ranges)


class MocapCorruption:
    """Noise and dropouts on the poses the policy observes, one decision at a time."""

    def __init__(self, noise: MocapNoise, decision_s: float, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self._longest = max(1, round(noise.dropout_s / decision_s))
        self._dropped = 0

    def reset(self) -> None:
        self._dropped = 0

    def __call__(self, pose: MocapPose) -> MocapPose:
        noise = self.noise
        if self._dropped == 0 and noise.dropout > 0.0 and self.rng.random() < noise.dropout:
            self._dropped = int(self.rng.integers(1, self._longest + 1))
        if self._dropped > 0:
            self._dropped -= 1
            return MocapPose(pose.body, pose.capture_time_s, pose.position_m, pose.quaternion_wxyz, valid=False)
        if noise.noise_m == 0.0 and noise.noise_rad == 0.0:
            return pose
        position = pose.position_m + self.rng.normal(0.0, noise.noise_m, 3)
        turn = self.rng.normal(0.0, noise.noise_rad) if noise.noise_rad > 0.0 else 0.0
        half = 0.5 * turn  # a small extra yaw: q ⊗ (cos, 0, 0, sin)
        w, x, y, z = pose.quaternion_wxyz
        c, s = math.cos(half), math.sin(half)
        quaternion = np.array([w * c - z * s, x * c + y * s, y * c - x * s, z * c + w * s])
        return MocapPose(pose.body, pose.capture_time_s, position, quaternion)


def describe(randomization: Randomization) -> str:
    ranges = _spans(randomization.ranges)
    m = randomization.mocap
    focus = "".join(
        f"; focus {f.name} ({100 * f.share:g} % of episodes): {_spans(f.ranges)}" for f in randomization.focus
    )
    return (
        f"{randomization.name}: {ranges}; mocap noise {m.noise_m * 1000:g} mm / {math.degrees(m.noise_rad):.2g}°, "
        f"dropouts {100 * m.dropout:g} % per decision up to {m.dropout_s:g} s{focus}"
    )
