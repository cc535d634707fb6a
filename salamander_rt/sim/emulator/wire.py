"""One serial line carrying both Dynamixel protocols: a parser that tells them apart.

Both headers begin ``FF FF``. The next bytes decide: ``FD 00`` is a Protocol 2.0 header (to a 1.0
parser it would be ID 0xFD with LEN 0, which is not a valid frame, so nothing is lost by reading
it as 2.0); any other byte except FF starts a Protocol 1.0 frame; ``FF FF FF`` is a run of header
bytes whose frame, if any, starts one byte later. Frames are decoded by the protocol modules'
``decode_at``, earliest start first, so a packet of one protocol right after a packet of the other
is found in order, and a rejected or corrupt candidate of either protocol only costs a one-byte
resynchronisation.
"""

from __future__ import annotations

from salamander_rt.sim.emulator import protocol1 as p1
from salamander_rt.sim.emulator import protocol2 as p2
from salamander_rt.sim.emulator.protocol1 import Scan

AnyPacket = p1.Packet | p2.Packet
"""A decoded frame of either protocol."""

MAX_PACKET_LEN = max(p1.MAX_PACKET_LEN, p2.MAX_PACKET_LEN)


def protocol_at(buf: bytes | bytearray, pos: int) -> int | None:
    """Which protocol a frame starting at ``buf[pos]`` (an ``FF FF``) would be: 1, 2, or ``None`` if
    the bytes so far cannot tell (only ``FF FF`` or ``FF FF FD`` available)."""
    if len(buf) - pos < 3:
        return None
    if buf[pos + 2] != 0xFD:
        return 1
    if len(buf) - pos < 4:
        return None
    return 2 if buf[pos + 3] == 0x00 else 1


class MixedParser:
    """Streaming parser for a line with Protocol 1.0 and 2.0 traffic.

    :meth:`feed` returns ``(protocol, packet)`` pairs (protocol 1 or 2) in stream order; frames may
    be split across feeds at any byte. Garbage is skipped (``discarded_bytes``); complete frames
    that fail their check are dropped and counted per protocol (``checksum_errors`` for 1.0,
    ``crc_errors`` and ``stuffing_errors`` for 2.0), and scanning resumes one byte after their
    start. Fewer than ``MAX_PACKET_LEN`` bytes stay buffered between feeds; :meth:`flush` (for a
    line that went idle) gives up on incomplete frames, e.g. a false header in garbage.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.checksum_errors = 0
        self.crc_errors = 0
        self.stuffing_errors = 0
        self.discarded_bytes = 0

    @property
    def bad_packets(self) -> int:
        """Complete frames of either protocol dropped for a failed check."""
        return self.checksum_errors + self.crc_errors + self.stuffing_errors

    @property
    def pending(self) -> int:
        """Bytes buffered towards an incomplete frame."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[tuple[int, AnyPacket]]:
        """Add ``data`` to the stream; return every frame it completes, tagged with its protocol."""
        self._buf += data
        return self._scan(final=False)

    def flush(self) -> list[tuple[int, AnyPacket]]:
        """The line is idle: treat incomplete frames as garbage, return what lies behind them."""
        return self._scan(final=True)

    def _scan(self, *, final: bool) -> list[tuple[int, AnyPacket]]:
        buf = self._buf
        out: list[tuple[int, AnyPacket]] = []
        pos = 0
        while True:
            start = buf.find(p1.HEADER, pos)
            if start < 0:
                keep = 1 if not final and len(buf) > pos and buf[-1] == 0xFF else 0
                self.discarded_bytes += len(buf) - keep - pos
                pos = len(buf) - keep
                break
            self.discarded_bytes += start - pos
            protocol = protocol_at(buf, start)
            if protocol is None:  # FF FF or FF FF FD at the very end
                if not final:
                    pos = start
                    break
                self.discarded_bytes += 1
                pos = start + 1
                continue
            result = p1.decode_at(buf, start) if protocol == 1 else p2.decode_at(buf, start)
            if result.scan is Scan.OK and result.packet is not None:
                out.append((protocol, result.packet))
                pos = start + result.length
                continue
            if result.scan is Scan.NEED_MORE and not final:
                pos = start
                break
            if result.scan is Scan.BAD_CHECK:
                if protocol == 1:
                    self.checksum_errors += 1
                else:
                    self.crc_errors += 1
            elif result.scan is Scan.MALFORMED:
                self.stuffing_errors += 1
            self.discarded_bytes += 1
            pos = start + 1
        del buf[:pos]
        return out
