"""The order in which :func:`run_overlapped` sends and receives, and what it frees when a bus fails."""

from __future__ import annotations

from typing import Any, cast

import pytest

from salamander_rt.backends.dynamixel.bus import DxlBus, Reply
from salamander_rt.backends.dynamixel.overlap import Transaction, run_overlapped
from salamander_rt.core.errors import BackendError


class FakeBus:
    def __init__(self, name: str, journal: list[str]) -> None:
        self.name, self.journal = name, journal

    def abandon(self) -> None:
        self.journal.append(f"abandon {self.name}")


def transaction(
    bus: FakeBus, label: str, plan_s: float, joint: int, *, sent: bool = True, fails: bool = False
) -> Transaction:
    def send() -> bool:
        bus.journal.append(f"send {label}")
        return sent

    def receive() -> dict[int, Reply]:
        bus.journal.append(f"receive {label}")
        if fails:
            raise BackendError(f"bus {bus.name}: the adapter is gone")
        return {joint: Reply(bytes([joint]), 0)}

    return Transaction(cast(DxlBus, cast(Any, bus)), send, receive, plan_s)


def test_one_bus_is_the_plain_sequence() -> None:
    journal: list[str] = []
    bus = FakeBus("a", journal)
    replies = run_overlapped([[transaction(bus, "sync", 0.003, 0), transaction(bus, "one", 0.001, 1)]])
    assert journal == ["send sync", "receive sync", "send one", "receive one"]
    assert sorted(replies) == [0, 1]


def test_every_bus_sends_first_then_the_reply_due_first_is_taken() -> None:
    journal: list[str] = []
    legs, spine = FakeBus("legs", journal), FakeBus("spine", journal)
    replies = run_overlapped([[transaction(legs, "legs", 0.003, 0)], [transaction(spine, "spine", 0.001, 8)]])
    assert journal == ["send legs", "send spine", "receive spine", "receive legs"]
    assert sorted(replies) == [0, 8]


def test_a_transaction_that_did_not_go_out_is_skipped() -> None:
    journal: list[str] = []
    bus = FakeBus("a", journal)
    replies = run_overlapped([[transaction(bus, "lost", 0.001, 0, sent=False), transaction(bus, "next", 0.001, 1)]])
    assert journal == ["send lost", "send next", "receive next"]
    assert sorted(replies) == [1]


def test_a_failing_bus_frees_the_port_of_the_other_one_in_flight() -> None:
    journal: list[str] = []
    legs, spine = FakeBus("legs", journal), FakeBus("spine", journal)
    with pytest.raises(BackendError, match="adapter is gone"):
        run_overlapped([[transaction(legs, "legs", 0.003, 0)], [transaction(spine, "spine", 0.001, 8, fails=True)]])
    assert journal == ["send legs", "send spine", "receive spine", "abandon legs"]
