"""Unit conversions between servo ticks and SI joint angles.

``angle_rad = sign * (tick - 512) * RAD_PER_TICK + zero_offset_rad`` where ``sign`` and
``zero_offset_rad`` come from the joint's calibration. Works on scalars and numpy arrays.

Speed and load registers hold a 10-bit magnitude and the direction in bit 10 (set = CW, i.e. towards
lower ticks); the signed value is then scaled by the unit and the calibration sign. Load is an
*estimate* of the output torque as a fraction of the maximum (0.1 % per unit), not a measurement.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from salamander_rt.servos.specs import (
    CENTER_TICK,
    LOAD_FRACTION_PER_UNIT,
    POSITION_TICKS,
    RAD_PER_TICK,
    SPEED_RAD_S_PER_UNIT,
)

DIRECTION_BIT = 1 << 10
"""Present speed/load: bit 10 set = clockwise (decreasing ticks); bits 0–9 the magnitude."""

MAGNITUDE_MASK = DIRECTION_BIT - 1


def ticks_to_rad(ticks: ArrayLike, sign: ArrayLike = 1.0, zero_offset_rad: ArrayLike = 0.0) -> NDArray[np.float64]:
    """Servo position ticks → calibrated joint angle in rad."""
    t = np.asarray(ticks, dtype=np.float64)
    offset = np.asarray(zero_offset_rad, dtype=np.float64)
    return np.asarray(np.asarray(sign, dtype=np.float64) * (t - CENTER_TICK) * RAD_PER_TICK + offset)


def rad_to_ticks(angle_rad: ArrayLike, sign: ArrayLike = 1.0, zero_offset_rad: ArrayLike = 0.0) -> NDArray[np.int64]:
    """Calibrated joint angle in rad → nearest servo position tick, clipped to 0–1023."""
    a = np.asarray(angle_rad, dtype=np.float64) - np.asarray(zero_offset_rad, dtype=np.float64)
    t = np.rint(a / (np.asarray(sign, dtype=np.float64) * RAD_PER_TICK)) + CENTER_TICK
    return np.asarray(np.clip(t, 0, POSITION_TICKS - 1), dtype=np.int64)


def quantize_rad(angle_rad: ArrayLike, sign: ArrayLike = 1.0, zero_offset_rad: ArrayLike = 0.0) -> NDArray[np.float64]:
    """Round an angle to what the servo can represent (one tick ≈ 0.293°)."""
    return ticks_to_rad(rad_to_ticks(angle_rad, sign, zero_offset_rad), sign, zero_offset_rad)


class RegisterRounding:
    """What registers can hold, applied in place: ``clip(rint(value / unit), low, high) · unit``.

    ``unit``, ``low`` and ``high`` (in units) are arrays of the values' shape, built once, so that a
    tick's conversion is five ufuncs on preallocated memory and no temporaries (rounding is half to
    even, like ``np.round``)."""

    def __init__(self, unit: ArrayLike, low: ArrayLike = -np.inf, high: ArrayLike = np.inf) -> None:
        unit, low, high = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (unit, low, high)))
        self.unit, self.low, self.high = unit.copy(), low.copy(), high.copy()

    @classmethod
    def stack(cls, rows: Sequence[RegisterRounding]) -> RegisterRounding:
        """One rounding for a block whose rows are rounded as ``rows`` say."""
        return cls(*(np.stack([getattr(r, name) for r in rows]) for name in ("unit", "low", "high")))

    def apply(self, value: NDArray[np.float64], out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Rounds ``value`` in place, or into ``out``."""
        out = value if out is None else out
        np.divide(value, self.unit, out=out)
        np.rint(out, out=out)
        np.maximum(out, self.low, out=out)
        np.minimum(out, self.high, out=out)
        np.multiply(out, self.unit, out=out)
        return out


class JointQuantizer:
    """:func:`quantize_rad` for one fixed set of per-joint signs and offsets, computed in place.

    The sim backend quantizes 9 angles twice a tick; this does it into a caller's buffer without
    temporaries. The results equal :func:`quantize_rad` bit for bit (``sign`` is ±1, so
    ``sign · (tick − 512) · step`` is the same product as ``(tick − 512) · (sign · step)``, and
    clipping to ``−512…511`` before adding the centre is the same as clipping to ``0…1023`` after)."""

    def __init__(self, sign: ArrayLike, zero_offset_rad: ArrayLike) -> None:
        self.offset = np.asarray(zero_offset_rad, dtype=np.float64)
        self.ticks_from_centre = RegisterRounding(
            np.asarray(sign, dtype=np.float64) * RAD_PER_TICK, -CENTER_TICK, POSITION_TICKS - 1 - CENTER_TICK
        )
        """Rounds ``angle − offset`` to whole ticks within the position range."""
        self.has_offset = bool(np.any(self.offset != 0.0))
        """False when every zero offset is 0 (the uncalibrated robot, the sim's default): then the offset's
        subtraction and addition are skipped (the result differs only where ``−0.0`` would have become
        ``+0.0``)."""

    def quantize(self, angle_rad: NDArray[np.float64], out: NDArray[np.float64]) -> NDArray[np.float64]:
        """``quantize_rad(angle_rad, sign, zero_offset_rad)`` written to ``out`` (may be ``angle_rad``)."""
        if not self.has_offset:
            return self.ticks_from_centre.apply(angle_rad, out=out)
        self.ticks_from_centre.apply(self.subtract_offset(angle_rad, out))
        return self.add_offset(out)

    def subtract_offset(self, angle_rad: NDArray[np.float64], out: NDArray[np.float64]) -> NDArray[np.float64]:
        """``angle − offset`` written to ``out`` (a plain copy when every offset is 0)."""
        if self.has_offset:
            np.subtract(angle_rad, self.offset, out=out)
        else:
            out[...] = angle_rad
        return out

    def add_offset(self, value: NDArray[np.float64]) -> NDArray[np.float64]:
        """``value + offset`` in place (nothing to do when every offset is 0)."""
        if self.has_offset:
            np.add(value, self.offset, out=value)
        return value


def decode_signed_10bit(raw: int) -> int:
    """Speed/load register value → signed units (+ = CCW, towards higher ticks)."""
    return int(signed_10bit_units(raw))


def signed_10bit_units(raw: ArrayLike) -> NDArray[np.int64]:
    """:func:`decode_signed_10bit` on scalars or arrays."""
    r = np.asarray(raw, dtype=np.int64)
    magnitude = r & MAGNITUDE_MASK
    return np.asarray(np.where(r & DIRECTION_BIT, -magnitude, magnitude))


def encode_signed_10bit(value: int) -> int:
    """Signed units → register value with the direction bit; the magnitude saturates at 1023."""
    magnitude = min(abs(int(value)), MAGNITUDE_MASK)
    return magnitude | DIRECTION_BIT if value < 0 else magnitude


def speed_raw_to_rad_s(raw: ArrayLike, sign: ArrayLike = 1.0) -> NDArray[np.float64]:
    return np.asarray(np.asarray(sign, dtype=np.float64) * signed_10bit_units(raw) * SPEED_RAD_S_PER_UNIT)


def speed_rad_s_to_raw(speed_rad_s: float, sign: float = 1.0) -> int:
    return encode_signed_10bit(round(sign * speed_rad_s / SPEED_RAD_S_PER_UNIT))


def load_raw_to_estimate(raw: ArrayLike, sign: ArrayLike = 1.0) -> NDArray[np.float64]:
    """Present load register → load estimate (signed fraction of maximum torque)."""
    return np.asarray(np.asarray(sign, dtype=np.float64) * signed_10bit_units(raw) * LOAD_FRACTION_PER_UNIT)


def load_estimate_to_raw(load_estimate: float, sign: float = 1.0) -> int:
    return encode_signed_10bit(round(sign * load_estimate / LOAD_FRACTION_PER_UNIT))


class TickEncoder:
    """:func:`rad_to_ticks` for one fixed set of per-joint signs and offsets, on plain floats (the lock-step
    plant converts nine angles at every physics step, where numpy's per-call cost outweighs its
    arithmetic). The numbers are :func:`rad_to_ticks`'s: the same IEEE operations, and Python's
    ``round`` rounds half to even as ``np.rint`` does."""

    def __init__(self, sign: ArrayLike, zero_offset_rad: ArrayLike) -> None:
        self._offset = [float(z) for z in np.asarray(zero_offset_rad, dtype=np.float64).reshape(-1)]
        self._scale = [float(s) * RAD_PER_TICK for s in np.asarray(sign, dtype=np.float64).reshape(-1)]
        if len(self._offset) != len(self._scale):
            raise ValueError(f"{len(self._scale)} signs for {len(self._offset)} zero offsets")

    def unclipped(self, angle_rad: Sequence[float]) -> list[int]:
        """The nearest ticks, not yet clipped to the register's range (for a reading that adds noise first)."""
        pairs = zip(angle_rad, self._offset, self._scale, strict=True)
        return [round((a - z) / scale) + CENTER_TICK for a, z, scale in pairs]

    def ticks(self, angle_rad: Sequence[float]) -> list[int]:
        """The nearest ticks, clipped to 0–1023."""
        return clip_ticks(self.unclipped(angle_rad))


def clip_ticks(ticks: Sequence[int]) -> list[int]:
    """Ticks clipped to the position register's range, 0–1023."""
    top = POSITION_TICKS - 1
    return [0 if t < 0 else (top if t > top else t) for t in ticks]


class FeedbackDecoder:
    """Present Position, Speed and Load registers of a set of joints → joint angles (rad), speeds (rad/s)
    and load estimates, by lookup: :func:`ticks_to_rad`, :func:`speed_raw_to_rad_s` and
    :func:`load_raw_to_estimate` evaluated once for every register value (so the same numbers), where a
    per-tick decode of nine values would pay numpy's per-call cost a dozen times."""

    def __init__(self, sign: ArrayLike, zero_offset_rad: ArrayLike) -> None:
        s = np.asarray(sign, dtype=np.float64).reshape(-1, 1)
        z = np.asarray(zero_offset_rad, dtype=np.float64).reshape(-1, 1)
        signed = np.arange(2 * DIRECTION_BIT).reshape(1, -1)
        self._rows = np.arange(s.shape[0])
        self._position = ticks_to_rad(np.arange(POSITION_TICKS).reshape(1, -1), s, z)
        self._speed = speed_raw_to_rad_s(signed, s)
        self._load = load_raw_to_estimate(signed, s)

    def decode(
        self, raw: Sequence[tuple[int, int, int]]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(position, speed, load)`` register values per joint, joint order → new arrays."""
        values = np.array(raw, dtype=np.intp)
        rows = self._rows
        return self._position[rows, values[:, 0]], self._speed[rows, values[:, 1]], self._load[rows, values[:, 2]]


VOLTS_PER_UNIT = 0.1
"""The voltage registers' unit (present voltage, voltage limits), both models."""


def voltage_raw_to_v(raw: int) -> float:
    """Present voltage register (0.1 V units) → volts."""
    return raw * VOLTS_PER_UNIT


def voltage_v_to_raw(voltage_v: float) -> int:
    return max(0, min(255, round(voltage_v * 10.0)))


def temperature_raw_to_c(raw: int) -> float:
    """Present temperature register (1 °C units) → °C."""
    return float(raw)


XL320_BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000}
"""XL-320 Baud Rate register → bit/s. The AX-12A's is 2 000 000 / (value + 1)."""


def baud_from_register(model: str, value: int) -> float:
    """The line speed (bit/s) a servo's Baud Rate register selects (0 for an undefined XL-320 value)."""
    if model == "XL-320":
        return float(XL320_BAUD_RATES.get(value, 0))
    return 2_000_000 / (value + 1)


def baud_to_register(model: str, baud: int) -> int:
    """The Baud Rate register value for ``baud``; raises ``ValueError`` for a rate the XL-320 lacks."""
    if model == "XL-320":
        for value, rate in XL320_BAUD_RATES.items():
            if rate == baud:
                return value
        raise ValueError(f"an XL-320 runs at {', '.join(map(str, XL320_BAUD_RATES.values()))} baud, not {baud}")
    return round(2_000_000 / baud) - 1
