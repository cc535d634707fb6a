"""The paper's reward, per policy step: ``R = w1·Δx + w2·Δd + w3·Δy + w4·C + H``.

==========  =======  ======================================================================
term        default  meaning (per policy step)
==========  =======  ======================================================================
``Δx``      w1 = 5   forward progress of the torso along the start heading (m)
``Δd``      w2 = 150 decrease of the torso's distance to the target (m)
``Δy``      w3 = 5   ``−|y − y_target|``: the torso's lateral deviation from the line to the target
                     (m), *always ≤ 0* — a penalty on lateral drift. The paper names the term for
                     stability without its sign or form. The per-step change ``|y_prev| − |y|`` is
                     potential-based shaping, which leaves the optimal policy unchanged; trained
                     with it the policy drifted (10 % success). The shipped policy uses
                     ``--reward lateral=80`` (docs/policy.md has the sweep)
``C``       w4 = 0.1 control cost ``−‖a‖²`` of the normalised action (each entry in −1…1)
``H``       0        constant healthy reward per step (the paper does not give its value)
==========  =======  ======================================================================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class RewardWeights:
    forward: float = 5.0
    distance: float = 150.0
    lateral: float = 5.0
    control: float = 0.1
    healthy: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def parse_weights(overrides: list[str]) -> RewardWeights:
    """``["lateral=20", ...]`` over the defaults; an unknown term or a non-number names the fix."""
    from salamander_rt.core.assignments import parse_assignments

    values = RewardWeights().as_dict()
    return RewardWeights(**{**values, **parse_assignments("--reward", overrides, values, "TERM=WEIGHT")})


def step_reward(
    weights: RewardWeights,
    previous_xy_m: NDArray[np.float64],
    xy_m: NDArray[np.float64],
    target_xy_m: tuple[float, float],
    action_normalised: NDArray[np.float64],
) -> float:
    """The reward of one policy step from the torso position before and after it."""
    target = np.asarray(target_xy_m, dtype=np.float64)
    dx = float(xy_m[0] - previous_xy_m[0])
    dd = float(np.linalg.norm(target - previous_xy_m) - np.linalg.norm(target - xy_m))
    dy = -float(abs(xy_m[1] - target[1]))
    control = -float(np.dot(action_normalised, action_normalised))
    return (
        weights.forward * dx
        + weights.distance * dd
        + weights.lateral * dy
        + weights.control * control
        + weights.healthy
    )
