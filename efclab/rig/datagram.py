"""The rig's UDP datagrams: little-endian, versioned, one per direction per 1 ms step.

Every datagram is a 24-byte header followed by ``count`` float64 values::

    offset  size  type      field
    0       4     bytes     magic b"EFCR"
    4       2     uint16    version (1)
    6       2     uint16    kind: 1 measurement (plant -> controller), 2 command (controller -> plant),
                            3 hello (controller -> plant: ready, payload [process id])
    8       4     uint32    sequence number: the control step k (a reply carries the number it answers)
    12      2     uint16    count: number of float64 values in the payload
    14      2     uint16    reserved, 0
    16      8     float64   simulated time t_k = k * dt, s
    24      8*count float64 payload

Measurement payload: for each damper j = 1 .. n, the four raw sensed signals in SI units (carbody lateral
acceleration m/s^2 and velocity m/s at the mounting point, secondary deflection m and its rate m/s), 4n values.
Command payload: one command per damper in the damper's unit (current A for the MR damper, damping N*s/m for
the ideal one), n values. A datagram whose length, magic, version, kind or count does not fit is malformed;
a payload with NaN or an infinite value is refused by the receiver (the plant then holds its previous command).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

MAGIC = b"EFCR"
VERSION = 1
MEASUREMENT = 1
COMMAND = 2
HELLO = 3
KINDS = (MEASUREMENT, COMMAND, HELLO)
HEADER = struct.Struct("<4sHHIHHd")
MAXIMUM_VALUES = 64
MAXIMUM_SIZE = HEADER.size + 8 * MAXIMUM_VALUES


class MalformedDatagram(ValueError):
    """A datagram that is not one of the rig's (the reason says why)."""


@dataclass(frozen=True)
class Datagram:
    """One decoded datagram: kind, sequence number, simulated time t_k in s, payload values (SI)."""

    kind: int
    sequence: int
    time_s: float
    values: tuple[float, ...]

    @property
    def finite(self) -> bool:
        return all(math.isfinite(value) for value in self.values)


def encode(kind: int, sequence: int, time_s: float, values) -> bytes:
    """The bytes of a datagram (little-endian header, float64 payload)."""
    values = [float(value) for value in values]
    if kind not in KINDS or len(values) > MAXIMUM_VALUES:
        raise ValueError(f"cannot encode a datagram of kind {kind} with {len(values)} values")
    header = HEADER.pack(MAGIC, VERSION, kind, sequence & 0xFFFFFFFF, len(values), 0, float(time_s))
    return header + struct.pack(f"<{len(values)}d", *values)


def decode(data: bytes) -> Datagram:
    """The datagram in ``data``; raises MalformedDatagram when it is short, foreign, of another version or kind,
    or its length disagrees with its count."""
    if len(data) < HEADER.size:
        raise MalformedDatagram(f"short datagram: {len(data)} bytes, the header alone is {HEADER.size}")
    magic, version, kind, sequence, count, _, time_s = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise MalformedDatagram("not an efclab rig datagram (magic)")
    if version != VERSION:
        raise MalformedDatagram(f"datagram version {version}, this rig speaks {VERSION}")
    if kind not in KINDS:
        raise MalformedDatagram(f"unknown datagram kind {kind}")
    if len(data) != HEADER.size + 8 * count:
        raise MalformedDatagram(f"datagram of {len(data)} bytes for {count} values")
    values = struct.unpack_from(f"<{count}d", data, HEADER.size)
    return Datagram(kind=kind, sequence=sequence, time_s=time_s, values=tuple(values))
