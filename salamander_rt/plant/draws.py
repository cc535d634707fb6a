"""Random draws made a block at a time: one numpy call per block instead of one per use (a call costs
microseconds, the plant draws at every physics step or frame). A seeded :class:`numpy.random.Generator`
fills an array in order, so the values, and the order they are used in, are those of one draw per use."""

from __future__ import annotations

from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")

BLOCK = 1024
"""Draws per block."""


class BlockDraws(Generic[T]):
    """The next value of ``draw(n)`` (which returns ``n`` draws as a list), ``block`` at a time."""

    def __init__(self, draw: Callable[[int], list[T]], block: int = BLOCK) -> None:
        if block < 1:
            raise ValueError(f"block must be ≥ 1, got {block}")
        self._draw = draw
        self._block = block
        self._values: list[T] = []
        self._next = 0

    def next(self) -> T:
        if self._next == len(self._values):
            self._values = self._draw(self._block)
            self._next = 0
        value = self._values[self._next]
        self._next += 1
        return value
