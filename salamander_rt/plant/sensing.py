"""What a servo's present-value registers report, as the servo senses it (not the engine's truth).

All encodings are :mod:`salamander_rt.servos.units`'s (the host decodes with the same module), per
joint through its calibration sign and zero offset, so the host's conversions are exercised:

=====================  ============================================================================
register               plant model
=====================  ============================================================================
Present Position       the output angle (the potentiometer is on the output shaft, after the
                       backlash; petercorke.com on the AX-12A, assumed for the XL-320) rounded to
                       the nearest tick (``units.rad_to_ticks``), plus ADC noise: an integer drawn
                       **uniformly from −n … n** (n = ``position_noise_ticks``), independently at every
                       reading (drawn in blocks from the seeded generator), then clipped to 0–1023.
                       Bounded by construction (a tick ±n, never more); n = 0 is the ideal quantised
                       sensor. This reading is also what the firmware law uses (:mod:`.servo_law`):
                       the same noise enters the loop.
Present Speed          the output speed quantised to the 0.111 rpm unit, direction bit 10 set = CW
                       (``units.speed_rad_s_to_raw``; the magnitude saturates at 1023 ≈ 114 rpm).
                       The firmware's own estimate is slower and coarser (updates every ~130 ms per
                       Tira-Thompson, plant-sources §1f): not modelled.
Present Load           the **applied PWM**, not torque: ``duty`` as a fraction of full PWM in the
                       load units (``units.load_estimate_to_raw``: 0.1 % per unit, so full PWM is 1000),
                       the direction bit giving the drive's direction. The AX/XL have no torque or
                       current sensor ("Present Load is the PWM currently applied", plant-sources §1c).
Present Voltage        the rail's terminal voltage in 0.1 V units (``units.voltage_v_to_raw``).
Present Temperature    the winding node's temperature (:mod:`.thermal`), rounded to 1 °C, 0–255.
=====================  ============================================================================

Directions. The firmware law's duty is in the servo's tick direction (+ = towards higher ticks):
:meth:`ServoSensing.load_raw` takes that duty as is. The engine's angles and speeds are in the
joint convention: the position and speed encoders apply the joint's sign (``tick = 512 + sign·(angle −
offset)/step``). A duty in the tick frame is ``sign ×`` the duty in the joint frame; the motor, friction
and supply models are unchanged when duty, speed and torques all flip sign, so they may run in either.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from salamander_rt.plant.draws import BlockDraws
from salamander_rt.servos.units import (
    TickEncoder,
    clip_ticks,
    load_estimate_to_raw,
    speed_rad_s_to_raw,
    voltage_v_to_raw,
)

TEMPERATURE_REGISTER_MAX = 255


def temperature_c_to_raw(temperature_c: float) -> int:
    """Present Temperature register (1 °C units, one byte)."""
    return max(0, min(TEMPERATURE_REGISTER_MAX, round(temperature_c)))


class ServoSensing:
    """The sensors of all servos, in joint-table order.

    ``sign`` and ``zero_offset_rad`` are the joints' calibration (``robot.toml``), ``noise_ticks`` each
    servo's ±n; ``rng`` a seeded generator (the plant's only source of sensor noise)."""

    def __init__(
        self,
        sign: ArrayLike,
        zero_offset_rad: ArrayLike,
        noise_ticks: Sequence[int],
        rng: np.random.Generator,
    ) -> None:
        self.sign = np.asarray(sign, dtype=np.float64).copy()
        self.zero_offset_rad = np.asarray(zero_offset_rad, dtype=np.float64).copy()
        self.noise_ticks = np.asarray(noise_ticks, dtype=np.int64).copy()
        if self.noise_ticks.shape != self.sign.shape or self.zero_offset_rad.shape != self.sign.shape:
            raise ValueError("sign, zero_offset_rad and noise_ticks must have one entry per servo")
        if np.any(self.noise_ticks < 0):
            raise ValueError(f"noise_ticks must be ≥ 0, got {self.noise_ticks.tolist()}")
        self._noisy = bool(np.any(self.noise_ticks > 0))
        self._sign_list = [float(s) for s in self.sign]
        self._encoder = TickEncoder(self.sign, self.zero_offset_rad)
        self.reseed(rng)

    def reseed(self, rng: np.random.Generator) -> None:
        """Draw the noise from ``rng`` from now on (what a fresh :class:`ServoSensing` would draw)."""
        self.rng = rng
        self._noise = BlockDraws(self._draw_noise).next
        """The next reading's noise, one integer per servo."""

    def _draw_noise(self, readings: int) -> list[list[int]]:
        n = self.noise_ticks
        noise: list[list[int]] = self.rng.integers(-n, n + 1, size=(readings, len(n))).tolist()
        return noise

    def position_ticks(self, output_rad: ArrayLike) -> list[int]:
        """Present Position (and the firmware's own reading) for the output angles (rad, joint frame):
        :meth:`firmware_ticks` of any array-like."""
        return self.firmware_ticks(np.asarray(output_rad, dtype=np.float64).reshape(-1).tolist())

    def firmware_ticks(self, output_rad: Sequence[float]) -> list[int]:
        """The reading on plain floats (the firmware's, at every physics step): the nearest tick plus the
        noise, then clipped to 0–1023."""
        ticks = self._encoder.unclipped(output_rad)
        if self._noisy:
            ticks = [t + n for t, n in zip(ticks, self._noise(), strict=True)]
        return clip_ticks(ticks)

    def speed_raw(self, output_speed_rad_s: Sequence[float]) -> list[int]:
        """Present Speed registers for the output speeds (rad/s, joint frame)."""
        return [speed_rad_s_to_raw(float(w), s) for w, s in zip(output_speed_rad_s, self._sign_list, strict=True)]

    def load_raw(self, duty: Sequence[float]) -> list[int]:
        """Present Load registers for the applied duties (tick frame, [−1, 1])."""
        return [load_estimate_to_raw(float(d)) for d in duty]

    def voltage_raw(self, voltage_v: Sequence[float]) -> list[int]:
        """Present Voltage registers for each servo's terminal voltage."""
        return [voltage_v_to_raw(float(v)) for v in voltage_v]

    def temperature_raw(self, temperature_c: Sequence[float]) -> list[int]:
        """Present Temperature registers."""
        return [temperature_c_to_raw(float(t)) for t in temperature_c]
