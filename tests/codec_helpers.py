"""Helpers shared by the codec tests."""

from __future__ import annotations

from typing import Any, Protocol


class _Parser(Protocol):
    @property
    def pending(self) -> int: ...

    def feed(self, data: bytes) -> list[Any]: ...

    def flush(self) -> list[Any]: ...


def parse_chunks(parser: _Parser, chunks: list[bytes], max_packet_len: int) -> list[Any]:
    """Feed ``chunks`` one by one (the buffer must stay bounded), then flush."""
    out: list[Any] = []
    for chunk in chunks:
        out += parser.feed(chunk)
        assert parser.pending < max_packet_len
    return out + parser.flush()


def occurs_overlapping(stream: bytes, encoded: bytes, start: int, end: int) -> bool:
    """Whether ``encoded`` occurs in ``stream`` somewhere overlapping ``stream[start:end]``."""
    at = stream.find(encoded)
    while at >= 0:
        if at < end and at + len(encoded) > start:
            return True
        at = stream.find(encoded, at + 1)
    return False
