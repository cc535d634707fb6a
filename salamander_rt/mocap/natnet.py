"""OptiTrack NatNet: frame-of-data packets (encode for the emulator, decode for the host) and a UDP
source.

Decoding uses the maintained pure-Python ``natnet`` package (``DataFrame.read_from_buffer``), which
follows the bitstream version gates (3.x, 4.x including 4.1's per-section byte counts); we evaluated
it and its client, and use only the parser: its client needs Motive's command-channel handshake,
and our receiver has to survive any packet. Encoding is ours (no library writes NatNet), so the
emulator's packets are checked by someone else's parser in the tests.

Frame-of-data layout written here (little-endian): ``uint16 message id (7), uint16 payload size``,
frame number, then for each section a count (4.1+: followed by the section's byte size): marker sets
(0), unlabeled markers (0), rigid bodies (id, xyz, quaternion xyzw, [< 3.0: markers], mean error,
params with bit 0 = tracking valid), skeletons (0), [4.1+: assets (0)], labeled markers (0), force
plates (0), devices (0); suffix: timecode, sub-timecode, timestamp (double seconds on Motive's
clock), camera mid-exposure / data received / transmit stamps (3.0+, ticks), [4.1+: precision
timestamp seconds and fraction], params.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

NAT_FRAMEOFDATA = 7
DEFAULT_DATA_PORT = 1511
DEFAULT_MULTICAST = "239.255.42.99"
SUPPORTED_VERSIONS = ((3, 0), (3, 1), (4, 0), (4, 1))


@dataclass(frozen=True)
class RigidBodySample:
    """One rigid body in Motive's frame (Y-up), metres, quaternion (x, y, z, w) as on the wire."""

    body_id: int
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    mean_error_m: float = 0.0
    tracking_valid: bool = True


@dataclass(frozen=True)
class FrameOfData:
    frame_number: int
    bodies: tuple[RigidBodySample, ...]
    timestamp_s: float
    stamp_mid_exposure: int = 0
    stamp_transmit: int = 0


def _section(count: int, body: bytes, version: tuple[int, int]) -> bytes:
    if version >= (4, 1):
        return struct.pack("<II", count, len(body)) + body
    return struct.pack("<I", count) + body


def encode_frame(frame: FrameOfData, version: tuple[int, int] = (4, 1)) -> bytes:
    """A complete NatNet frame-of-data packet for the given bitstream version."""
    payload = bytearray(struct.pack("<I", frame.frame_number))
    payload += _section(0, b"", version)  # marker sets
    payload += _section(0, b"", version)  # unlabeled markers
    bodies = bytearray()
    for b in frame.bodies:
        bodies += struct.pack("<I3f4f", b.body_id, *b.position, *b.quat_xyzw)
        if version < (3, 0):
            bodies += struct.pack("<I", 0)
        bodies += struct.pack("<fH", b.mean_error_m, 1 if b.tracking_valid else 0)
    payload += _section(len(frame.bodies), bytes(bodies), version)
    payload += _section(0, b"", version)  # skeletons
    if version >= (4, 1):
        payload += _section(0, b"", version)  # assets
    payload += _section(0, b"", version)  # labeled markers
    payload += _section(0, b"", version)  # force plates
    payload += _section(0, b"", version)  # devices
    payload += struct.pack("<IId", 0, 0, frame.timestamp_s)
    if version >= (3, 0):
        payload += struct.pack("<QQQ", frame.stamp_mid_exposure, frame.stamp_transmit, frame.stamp_transmit)
    if version >= (4, 1):
        payload += struct.pack("<II", int(frame.timestamp_s), 0)
    payload += struct.pack("<H", 0)
    return struct.pack("<HH", NAT_FRAMEOFDATA, len(payload)) + bytes(payload)


class NatNetDecodeError(ValueError):
    """A packet that is not a well-formed frame of data for the configured version."""


def decode_frame(packet: bytes, version: tuple[int, int] = (4, 1)) -> FrameOfData | None:
    """Parse a packet; ``None`` for other message types; :class:`NatNetDecodeError` if malformed."""
    from natnet.data_frame import DataFrame
    from natnet.packet_buffer import PacketBuffer
    from natnet.version import Version

    if len(packet) < 4:
        raise NatNetDecodeError(f"{len(packet)} bytes is shorter than a NatNet header")
    message_id, size = struct.unpack_from("<HH", packet)
    if message_id != NAT_FRAMEOFDATA:
        return None
    if size != len(packet) - 4:
        raise NatNetDecodeError(f"payload is {len(packet) - 4} bytes but the header says {size}")
    try:
        frame = DataFrame.read_from_buffer(PacketBuffer(packet[4:]), Version(*version))
    except (struct.error, UnicodeDecodeError, IndexError, ValueError, TypeError) as exc:
        raise NatNetDecodeError(f"malformed frame of data: {exc}") from None
    bodies = tuple(
        RigidBodySample(
            int(rb.id_num),
            tuple(float(v) for v in rb.pos),  # type: ignore[arg-type]
            tuple(float(v) for v in rb.rot),  # type: ignore[arg-type]
            float(rb.marker_error or 0.0),
            bool(rb.tracking_valid) if rb.tracking_valid is not None else True,
        )
        for rb in frame.rigid_bodies
    )
    suffix = frame.suffix
    return FrameOfData(
        int(frame.prefix.frame_number),
        bodies,
        float(suffix.timestamp),
        int(suffix.stamp_camera_mid_exposure or 0),
        int(suffix.stamp_transmit or 0),
    )
