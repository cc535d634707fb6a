"""Motion capture as OptiTrack Motive sends it: a timing and noise model of the frame stream (no sockets).

Frames are captured at ``rate_hz`` (frame ``k`` at ``start_s + k/rate_hz``) and delivered later:

- **latency**: ``latency_s`` after capture. PrimeX 41 camera latency is 5.56 ms at 20–180 Hz and
  4.17 ms at 240 Hz, plus Motive's solve and ≈ 0.2 ms to NatNet (docs.optitrack.com, "Latency
  Measurements"); a comparable optical system measured 6–7 ms end to end at 200 Hz (Qualisys at ETH
  Zürich). Default 6 ms.
- **jitter**: plus a uniform draw in ``±jitter_frames`` frame periods, then clipped so that a frame is
  never delivered before it is captured, nor before the frame ahead of it (delivery order is kept, as
  one UDP stream from one Motive host keeps it). So ``latency − j/rate ≤ delivery − capture ≤ latency
  + j/rate``, with the clip only raising the lower end. Default ±1 frame (plant-sources §3).
- **noise**: Gaussian, independent per axis and frame, std ``noise_m`` on the position (PrimeX 22:
  0.02–0.07 mm over the volume, arXiv 2502.21189; default 0.05 mm); the orientation is noise-free.
- **dropouts**: starts form a Poisson process of ``dropouts_per_min`` (on capture time); each lasts a
  duration uniform in ``dropout_s = (min, max)`` (default 50–500 ms, plant-sources §3); overlapping
  ones merge. Frames captured inside one still arrive (Motive keeps streaming) but with tracking
  ``valid = False`` (NatNet's per-rigid-body valid flag) and the last valid pose held (none yet: the
  sample, unflagged noise included). No OptiTrack dropout rate is published (plant-sources GAPS):
  the default 1 per minute is an estimate.

The same model serves a lock-step backend (``now_s`` = sim time) and the emulator's NatNet stream
(``now_s`` = ``time.monotonic()``): :meth:`MotiveStream.poll` samples every capture due by ``now_s``
through ``pose_at(capture_s)`` and returns every frame delivered by ``now_s``, in order;
:meth:`MotiveStream.next_event_s` says when to call next. Call ``poll`` at least once per frame period
so that captures are sampled on time: ``pose_at`` receives the capture time and may interpolate, but a
lock-step caller usually returns the present pose, which is then up to one poll interval late.
The random draws are made per frame in frame order from separate streams (jitter, noise, dropouts),
so a realisation depends on the seed only, not on how often ``poll`` is called.

``MotiveParams()`` with ``latency_s = jitter_frames = noise_m = dropouts_per_min = 0`` is ideal
mocap (:meth:`MotiveParams.ideal`).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from salamander_rt.plant.draws import BlockDraws

Pose = tuple[Sequence[float], Sequence[float]]
"""Position (m, x y z) and orientation quaternion (w, x, y, z)."""
PoseAt = Callable[[float], Pose]
"""The true pose at a capture time (s, on the caller's clock)."""


@dataclass(frozen=True)
class MotiveParams:
    """The stream's timing and noise (the plant file's ``[mocap]``; defaults documented above)."""

    rate_hz: float = 120.0
    latency_s: float = 0.006
    jitter_frames: float = 1.0
    noise_m: float = 5e-5
    dropouts_per_min: float = 1.0
    dropout_s: tuple[float, float] = (0.05, 0.5)

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    def ideal(self) -> MotiveParams:
        """The same rate with no latency, jitter, noise or dropouts."""
        return dataclasses.replace(self, latency_s=0.0, jitter_frames=0.0, noise_m=0.0, dropouts_per_min=0.0)


@dataclass(frozen=True)
class MocapFrame:
    """One delivered frame: what the NatNet packet carries, plus its delivery time."""

    frame_number: int
    capture_s: float
    """Mid-exposure time on the caller's clock (the stamp a NatNet client reconstructs)."""
    delivery_s: float
    position_m: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float]
    valid: bool
    """NatNet's tracking-valid flag; False during a dropout (the pose is then the last valid one)."""


class MotiveStream:
    """The frame stream of one rigid body (the torso's tracked pivot), from ``start_s`` on."""

    def __init__(self, params: MotiveParams, seed: int, start_s: float = 0.0) -> None:
        if params.rate_hz <= 0.0:
            raise ValueError(f"rate_hz must be > 0, got {params.rate_hz}")
        low, high = params.dropout_s
        if not 0.0 < low <= high:
            raise ValueError(f"dropout_s must be 0 < min ≤ max, got {params.dropout_s}")
        self.params = params
        self.start_s = start_s
        jitter, noise, dropouts = np.random.SeedSequence(seed).spawn(3)
        jitter_rng, noise_rng = np.random.default_rng(jitter), np.random.default_rng(noise)
        j, sigma = params.jitter_frames, params.noise_m
        # a frame's draws, in frame order; a block at a time (the same values as one draw per frame)
        self._jitter: Callable[[], float] = BlockDraws(lambda n: jitter_rng.uniform(-j, j, n).tolist()).next
        noise_draws: BlockDraws[list[float]] = BlockDraws(lambda n: noise_rng.normal(0.0, sigma, (n, 3)).tolist())
        self._noise = noise_draws.next
        self._dropout_rng = np.random.default_rng(dropouts)
        self._next_frame = 0
        self._last_delivery_s = -math.inf
        self._queue: deque[MocapFrame] = deque()
        self._held: tuple[tuple[float, float, float], tuple[float, float, float, float]] | None = None
        self.dropouts: list[tuple[float, float]] = []
        """The dropout intervals ``[start, end)`` drawn so far (capture time), in order."""
        self._next_dropout_start_s = self._draw_dropout_start(start_s)

    # -- the schedule ----------------------------------------------------------------------------------
    def capture_time_s(self, frame_number: int) -> float:
        return self.start_s + frame_number * self.params.period_s

    def _draw_dropout_start(self, after_s: float) -> float:
        rate_per_s = self.params.dropouts_per_min / 60.0
        if rate_per_s <= 0.0:
            return math.inf
        return after_s + float(self._dropout_rng.exponential(1.0 / rate_per_s))

    def _in_dropout(self, capture_s: float) -> bool:
        while self._next_dropout_start_s <= capture_s:
            start = self._next_dropout_start_s
            low, high = self.params.dropout_s
            self.dropouts.append((start, start + float(self._dropout_rng.uniform(low, high))))
            self._next_dropout_start_s = self._draw_dropout_start(start)
        # newest first; one that started more than the longest duration ago (and all before it) is over
        longest = self.params.dropout_s[1]
        for start, end in reversed(self.dropouts):
            if start <= capture_s < end:
                return True
            if start + longest <= capture_s:
                break
        return False

    def _delivery_s(self, capture_s: float) -> float:
        p = self.params
        delivery = capture_s + p.latency_s
        if p.jitter_frames > 0.0:
            delivery += self._jitter() * p.period_s
        delivery = max(delivery, capture_s, self._last_delivery_s)
        self._last_delivery_s = delivery
        return delivery

    # -- the stream ------------------------------------------------------------------------------------
    def _capture(self, pose_at: PoseAt) -> None:
        k = self._next_frame
        self._next_frame += 1
        capture = self.capture_time_s(k)
        position, quaternion = pose_at(capture)
        x, y, z = (float(v) for v in position)
        if self.params.noise_m > 0.0:
            dx, dy, dz = self._noise()
            x, y, z = x + dx, y + dy, z + dz
        w, qx, qy, qz = (float(v) for v in quaternion)
        valid = not self._in_dropout(capture)
        if valid or self._held is None:
            pose = ((x, y, z), (w, qx, qy, qz))
            if valid:
                self._held = pose
        else:
            pose = self._held
        self._queue.append(MocapFrame(k, capture, self._delivery_s(capture), pose[0], pose[1], valid))

    def poll(self, now_s: float, pose_at: PoseAt) -> list[MocapFrame]:
        """Capture every frame due by ``now_s`` (sampling ``pose_at``), return those delivered by
        ``now_s`` (possibly none), oldest first."""
        while self.capture_time_s(self._next_frame) <= now_s:
            self._capture(pose_at)
        delivered = []
        queue = self._queue
        while queue and queue[0].delivery_s <= now_s:
            delivered.append(queue.popleft())
        return delivered

    def next_event_s(self) -> float:
        """When :meth:`poll` next has something to do: the next capture or the next delivery."""
        capture = self.capture_time_s(self._next_frame)
        return min(capture, self._queue[0].delivery_s) if self._queue else capture

    def pending(self) -> int:
        """Frames captured but not yet delivered."""
        return len(self._queue)
