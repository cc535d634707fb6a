"""Index arrays that can be slices: indexing by a slice gives a view (no copy, and writes go through)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def as_slice_if_consecutive(indices: NDArray[np.intp]) -> slice | NDArray[np.intp]:
    """``indices`` as a slice when they are consecutive and ascending; otherwise unchanged."""
    start = int(indices[0])
    if np.array_equal(indices, np.arange(start, start + len(indices))):
        return slice(start, start + len(indices))
    return indices
