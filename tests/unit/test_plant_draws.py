"""Block draws give the stream of one draw per use (the plant's seeded noise does not depend on the block)."""

from __future__ import annotations

import numpy as np
import pytest

from salamander_rt.plant.draws import BlockDraws


@pytest.mark.parametrize("block", [1, 3, 1024])
def test_block_draws_equal_one_draw_per_use(block: int) -> None:
    per_use, blocked = np.random.default_rng(7), np.random.default_rng(7)
    normal = BlockDraws(lambda n: blocked.normal(0.0, 2.0, (n, 3)).tolist(), block)
    assert [normal.next() for _ in range(50)] == [per_use.normal(0.0, 2.0, 3).tolist() for _ in range(50)]
    per_use, blocked = np.random.default_rng(8), np.random.default_rng(8)
    uniform = BlockDraws(lambda n: blocked.uniform(-1.0, 1.0, n).tolist(), block)
    assert [uniform.next() for _ in range(50)] == [float(per_use.uniform(-1.0, 1.0)) for _ in range(50)]


def test_block_must_be_positive() -> None:
    with pytest.raises(ValueError, match="block must be ≥ 1"):
        BlockDraws(lambda n: [0] * n, 0)
