"""Several buses' read transactions on their wires at the same time, from the control thread alone.

With the legs (XL-320, Protocol 2.0) on one adapter and the spine (AX-12A, Protocol 1.0) on a second,
a tick's reads should cost the slower bus, not the sum. Each transaction is split where the SDK splits
it: the instruction goes out (:attr:`Transaction.send`), and its reply is taken later
(:attr:`Transaction.receive`). Every bus sends its first instruction at once; then the control thread
takes the reply due first by the bus plan (the other bus's reply waits in its port's kernel buffer,
nothing is lost), sends that bus's next instruction, and so on. On one bus this is the plain sequence
of transactions. No thread is involved: nothing else in the control process needs the GIL in the
tick, and no thread wake-up is on a tick's path.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from salamander_rt.backends.dynamixel.bus import DxlBus, Reply


@dataclass(frozen=True)
class Transaction:
    """One read transaction on ``bus``: its instruction, its reply (by joint index), its plan time."""

    bus: DxlBus
    send: Callable[[], bool]
    """Puts the instruction on the wire; ``False`` if it did not go (there is no reply to take)."""
    receive: Callable[[], dict[int, Reply]]
    """The replies that came, by joint index."""
    plan_s: float
    """Instruction and reply bytes at the baud rate plus the latency-timer wait (which reply is due first)."""


def run_overlapped(per_bus: Sequence[Sequence[Transaction]]) -> dict[int, Reply]:
    """Each bus's transactions in their order, the buses at the same time; every reply that came."""
    queues: list[Iterator[Transaction]] = [iter(transactions) for transactions in per_bus]
    in_flight: dict[int, tuple[float, Transaction]] = {}
    """Bus position → (when its reply is due by the plan, the transaction)."""
    replies: dict[int, Reply] = {}

    def send_next(position: int) -> None:
        for transaction in queues[position]:
            if transaction.send():
                in_flight[position] = (time.monotonic() + transaction.plan_s, transaction)
                return

    try:
        for position in range(len(queues)):
            send_next(position)
        while in_flight:
            position = min(in_flight, key=lambda p: in_flight[p][0])
            _, transaction = in_flight.pop(position)
            replies.update(transaction.receive())
            send_next(position)
    finally:
        for _, transaction in in_flight.values():  # an error on one bus: free the others' ports
            transaction.bus.abandon()
    return replies
