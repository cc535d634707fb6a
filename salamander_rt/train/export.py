"""ONNX export of a trained SAC actor: input ``obs`` (float32, N × obs size), output ``action``
(float32, N × action joints, rad, within the action bounds), with the metadata the runtime checks.

The graph is the deterministic policy: MLP → mean → tanh → affine map onto ``[low, high]`` (what
stable-baselines3's ``predict(deterministic=True)`` returns). :func:`check_export` compares the two.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from numpy.typing import NDArray

from salamander_rt.control.policy import INPUT_NAME, OUTPUT_NAME, metadata_key

EXPORT_TOLERANCE = 1e-5


class DeterministicActor(torch.nn.Module):
    """SAC's squashed-Gaussian actor reduced to its mean action, scaled to the bounds (rad)."""

    def __init__(self, actor: Any, low: NDArray[np.float64], high: NDArray[np.float64]) -> None:
        super().__init__()
        self.latent_pi = actor.latent_pi
        self.mu = actor.mu
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("span", torch.as_tensor(high - low, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        squashed = torch.tanh(self.mu(self.latent_pi(obs)))
        return self.low + 0.5 * (squashed + 1.0) * self.span  # type: ignore[operator]


def export_onnx(model: Any, path: Path, metadata: dict[str, object]) -> None:
    """Write the deterministic actor of the SB3 ``model`` to ``path`` with ``metadata`` (JSON values)."""
    space = model.action_space
    actor = DeterministicActor(model.policy.actor, space.low.astype(np.float64), space.high.astype(np.float64)).eval()
    size = int(model.observation_space.shape[0])
    path.parent.mkdir(parents=True, exist_ok=True)
    with torch.no_grad():
        torch.onnx.export(
            actor,
            (torch.zeros(1, size),),
            str(path),
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
            opset_version=17,
            dynamo=False,
        )
    write_metadata(path, metadata)


def write_metadata(path: Path, metadata: dict[str, object]) -> None:
    """Replace the model's metadata with ``metadata`` (each value stored as JSON)."""
    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key = metadata_key(key)
        entry.value = json.dumps(value)
    onnx.save(proto, str(path))


def update_metadata(path: Path, key: str, value: object) -> None:
    """Set one metadata entry (JSON) of an exported policy, keeping the others."""
    proto = onnx.load(str(path))
    for entry in proto.metadata_props:
        if entry.key == metadata_key(key):
            entry.value = json.dumps(value)
            break
    else:
        entry = proto.metadata_props.add()
        entry.key, entry.value = metadata_key(key), json.dumps(value)
    onnx.save(proto, str(path))


def check_export(model: Any, path: Path, observations: NDArray[np.float32]) -> float:
    """Largest |ONNX − SB3 deterministic| action over ``observations``; raises past the tolerance."""
    import onnxruntime as ort

    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    onnx_action = session.run([OUTPUT_NAME], {INPUT_NAME: observations.astype(np.float32)})[0]
    sb3_action, _ = model.predict(observations, deterministic=True)
    error = float(np.max(np.abs(onnx_action - sb3_action)))
    if error > EXPORT_TOLERANCE:
        raise RuntimeError(f"ONNX export differs from the policy by {error:.3g} rad (tolerance {EXPORT_TOLERANCE:g})")
    return error
