"""Dynamixel Protocol 1.0 and 2.0 packets: pure encode/decode, no I/O.

Protocol 1.0 (reference section 7.1)::

    FF FF | ID | LEN | INST/ERR | params | CKS      LEN = n_params + 2
    CKS = ~(ID + LEN + INST/ERR + sum(params)) & 0xFF

Protocol 2.0 (reference section 8.1)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | params | CRC_L CRC_H   LEN = n_stuffed + 3
    status: INST = 0x55, then ERR, then params                      LEN = n_stuffed + 4

The CRC is CRC-16/BUYPASS (poly 0x8005, init 0, no reflection) over every byte from the
first FF to the last (stuffed) parameter. Byte stuffing inserts an FD after every FF FF FD
in the instruction/parameter region so that the header never appears inside a packet.

A Protocol 1.0 instruction and a status look alike on the wire (byte 4 is INST or ERR),
so a decoder is told which one it expects. :class:`PacketFinder` pulls whole packets out
of a byte stream that may be split anywhere, carry junk, or hold corrupted packets; it
resynchronises one byte at a time and counts what it skipped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

from laserturret.errors import ChecksumError, FramingError

P1_HEADER = b"\xff\xff"
P2_HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
P2_STATUS_INST = 0x55
# An FF FF FD inside a packet is sent as FF FF FD FD (reference 8.1).
_STUFF_PATTERN = b"\xff\xff\xfd"
# Longest P2 packet the finder accepts; the SDK's own receive limit is 1024 bytes.
P2_MAX_LENGTH = 1024

Kind = Literal["instruction", "status"]


class Inst(IntEnum):
    """Instruction codes (reference tables 7.1 and 8.1)."""

    PING = 0x01
    READ = 0x02
    WRITE = 0x03
    REG_WRITE = 0x04
    ACTION = 0x05
    FACTORY_RESET = 0x06
    REBOOT = 0x08
    CLEAR = 0x10
    STATUS = 0x55
    SYNC_READ = 0x82
    SYNC_WRITE = 0x83
    FAST_SYNC_READ = 0x8A
    BULK_READ = 0x92
    BULK_WRITE = 0x93
    FAST_BULK_READ = 0x9A


class P1Error(IntEnum):
    """Protocol 1.0 status error bits."""

    VOLTAGE = 0x01
    ANGLE_LIMIT = 0x02
    OVERHEATING = 0x04
    RANGE = 0x08
    CHECKSUM = 0x10
    OVERLOAD = 0x20
    INSTRUCTION = 0x40


class P2Error(IntEnum):
    """Protocol 2.0 status error codes (bits 0-6); bit 7 is the hardware alert."""

    RESULT_FAIL = 0x01
    INSTRUCTION = 0x02
    CRC = 0x03
    DATA_RANGE = 0x04
    DATA_LENGTH = 0x05
    DATA_LIMIT = 0x06
    ACCESS = 0x07


@dataclass(frozen=True, slots=True)
class Instruction:
    """An instruction packet (host to servo). ``params`` are unstuffed."""

    protocol: int
    dxl_id: int
    instruction: int
    params: bytes = b""


@dataclass(frozen=True, slots=True)
class Status:
    """A status packet (servo to host). ``params`` are unstuffed."""

    protocol: int
    dxl_id: int
    error: int
    params: bytes = b""


Packet = Instruction | Status


# --- checksums -------------------------------------------------------------------------


def p1_checksum(body: bytes | bytearray | memoryview) -> int:
    """Protocol 1.0 checksum of ``ID, LEN, INST/ERR, params`` (header excluded)."""
    return ~sum(body) & 0xFF


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, MSB first, no final XOR)."""
    crc = 0
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _CRC_TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def stuff(region: bytes) -> bytes:
    """Insert FD after every FF FF FD (Protocol 2.0 byte stuffing)."""
    return region.replace(_STUFF_PATTERN, _STUFF_PATTERN + b"\xfd")


def unstuff(region: bytes) -> bytes:
    """Undo :func:`stuff`; bytes that were never stuffed (the SDK's habit) pass unchanged."""
    return region.replace(_STUFF_PATTERN + b"\xfd", _STUFF_PATTERN)


# --- encoding --------------------------------------------------------------------------


def _check_id(protocol: int, dxl_id: int) -> None:
    if not 0 <= dxl_id <= BROADCAST_ID or (protocol == 2 and dxl_id in (0xFD, 0xFF)):
        raise FramingError(f"P{protocol}: invalid servo id {dxl_id}")


def _encode(protocol: int, dxl_id: int, region: bytes) -> bytes:
    _check_id(protocol, dxl_id)
    if protocol == 1:
        length = len(region) + 1
        if length > 0xFF:
            raise FramingError(f"P1 packet too long ({length + 4} bytes)")
        body = bytes((dxl_id, length)) + region
        return P1_HEADER + body + bytes((p1_checksum(body),))
    if protocol == 2:
        stuffed = stuff(region)
        length = len(stuffed) + 2
        if length + 7 > P2_MAX_LENGTH:
            raise FramingError(f"P2 packet too long ({length + 7} bytes)")
        head = P2_HEADER + bytes((dxl_id, length & 0xFF, length >> 8)) + stuffed
        return head + crc16(head).to_bytes(2, "little")
    raise FramingError(f"unknown protocol {protocol}")


def encode_instruction(pkt: Instruction) -> bytes:
    """The wire bytes of an instruction packet."""
    return _encode(pkt.protocol, pkt.dxl_id, bytes((pkt.instruction,)) + pkt.params)


def encode_status(pkt: Status) -> bytes:
    """The wire bytes of a status packet."""
    if pkt.protocol == 2:
        region = bytes((P2_STATUS_INST, pkt.error)) + pkt.params
    else:
        region = bytes((pkt.error,)) + pkt.params
    return _encode(pkt.protocol, pkt.dxl_id, region)


# --- parameter layouts (P1: 1-byte address/length, P2: 2-byte little endian) -----------


def _field(protocol: int, value: int) -> bytes:
    return value.to_bytes(1 if protocol == 1 else 2, "little")


def read_params(protocol: int, address: int, length: int) -> bytes:
    """READ parameters: address, length."""
    return _field(protocol, address) + _field(protocol, length)


def write_params(protocol: int, address: int, data: bytes) -> bytes:
    """WRITE / REG_WRITE parameters: address, data."""
    return _field(protocol, address) + data


def sync_write_params(protocol: int, address: int, length: int,
                      data: Mapping[int, bytes]) -> bytes:
    """SYNC_WRITE parameters: address, length, then ``ID + length bytes`` per servo."""
    out = bytearray(_field(protocol, address) + _field(protocol, length))
    for dxl_id, chunk in data.items():
        if len(chunk) != length:
            raise FramingError(f"sync write: servo {dxl_id} has {len(chunk)} bytes, not {length}")
        out.append(dxl_id)
        out += chunk
    return bytes(out)


def parse_address(protocol: int, params: bytes) -> tuple[int, bytes]:
    """Split WRITE parameters into (address, data)."""
    n = 1 if protocol == 1 else 2
    if len(params) < n:
        raise FramingError("write: parameters shorter than the address")
    return int.from_bytes(params[:n], "little"), params[n:]


def parse_read(protocol: int, params: bytes) -> tuple[int, int]:
    """READ parameters as (address, length)."""
    n = 1 if protocol == 1 else 2
    if len(params) != 2 * n:
        raise FramingError(f"read: {len(params)} parameter bytes, expected {2 * n}")
    return int.from_bytes(params[:n], "little"), int.from_bytes(params[n:], "little")


def parse_sync_write(protocol: int, params: bytes) -> tuple[int, int, dict[int, bytes]]:
    """SYNC_WRITE parameters as (address, length, {id: data})."""
    n = 1 if protocol == 1 else 2
    if len(params) < 2 * n:
        raise FramingError("sync write: no address/length")
    address = int.from_bytes(params[:n], "little")
    length = int.from_bytes(params[n:2 * n], "little")
    rest = params[2 * n:]
    if length == 0 or len(rest) % (length + 1):
        raise FramingError(f"sync write: {len(rest)} data bytes do not split into id + {length}")
    return address, length, {
        rest[i]: rest[i + 1:i + 1 + length] for i in range(0, len(rest), length + 1)
    }


def parse_bulk_read(protocol: int, params: bytes) -> list[tuple[int, int, int]]:
    """BULK_READ parameters as a list of (id, address, length).

    P1: ``00`` then ``len, id, addr`` per servo; P2: ``id, addr(2), len(2)`` per servo.
    """
    if protocol == 1:
        if not params or params[0] != 0 or (len(params) - 1) % 3:
            raise FramingError("P1 bulk read: bad parameter layout")
        return [(params[i + 1], params[i + 2], params[i]) for i in range(1, len(params), 3)]
    if len(params) % 5:
        raise FramingError("P2 bulk read: bad parameter layout")
    return [(params[i], int.from_bytes(params[i + 1:i + 3], "little"),
             int.from_bytes(params[i + 3:i + 5], "little")) for i in range(0, len(params), 5)]


def parse_sync_read(params: bytes) -> tuple[int, int, list[int]]:
    """P2 SYNC_READ parameters as (address, length, ids)."""
    if len(params) < 5:
        raise FramingError("sync read: too short")
    return (int.from_bytes(params[:2], "little"), int.from_bytes(params[2:4], "little"),
            list(params[4:]))


# --- decoding one frame ----------------------------------------------------------------


def _to_packet(protocol: int, dxl_id: int, region: bytes, kind: Kind) -> Packet:
    if protocol == 2:
        if region[0] == P2_STATUS_INST:
            if len(region) < 2:
                raise FramingError("P2 status without an error byte")
            return Status(2, dxl_id, region[1], region[2:])
        return Instruction(2, dxl_id, region[0], region[1:])
    if kind == "status":
        return Status(1, dxl_id, region[0], region[1:])
    return Instruction(1, dxl_id, region[0], region[1:])


def decode(frame: bytes, protocol: int, kind: Kind) -> Packet:
    """Decode exactly one packet.

    Raises:
        FramingError: wrong header, impossible length or ID, trailing bytes.
        ChecksumError: checksum or CRC mismatch.
    """
    if protocol == 1:
        if len(frame) < 6 or frame[:2] != P1_HEADER:
            raise FramingError("P1: no FF FF header or shorter than 6 bytes")
        if frame[3] + 4 != len(frame):
            raise FramingError(f"P1: LEN {frame[3]} does not match {len(frame)} bytes")
        if frame[2] == 0xFF:
            raise FramingError("P1: invalid servo id 255")
        if p1_checksum(frame[2:-1]) != frame[-1]:
            raise ChecksumError(f"P1: checksum {frame[-1]:#04x}, expected "
                                f"{p1_checksum(frame[2:-1]):#04x}")
        return _to_packet(1, frame[2], bytes(frame[4:-1]), kind)
    if len(frame) < 10 or frame[:4] != P2_HEADER:
        raise FramingError("P2: no FF FF FD 00 header or shorter than 10 bytes")
    length = frame[5] | frame[6] << 8
    if length + 7 != len(frame):
        raise FramingError(f"P2: LEN {length} does not match {len(frame)} bytes")
    if frame[4] in (0xFD, 0xFF):
        raise FramingError(f"P2: invalid servo id {frame[4]}")
    want = crc16(frame[:-2])
    if int.from_bytes(frame[-2:], "little") != want:
        raise ChecksumError(f"P2: CRC {frame[-2:].hex()}, expected {want:04x}")
    return _to_packet(2, frame[4], unstuff(bytes(frame[7:-2])), kind)


# --- stream finder ---------------------------------------------------------------------


class PacketFinder:
    """Extract packets from a byte stream, resynchronising after junk or damage.

    ``kind`` says what the stream carries: the host reads ``status`` packets, a
    simulated servo reads ``instruction`` packets. In Protocol 2.0 a packet of the other
    kind (an echo) is skipped and counted as ``foreign``.

    Counters: ``junk_bytes`` skipped while searching a header (the bytes of a rejected
    packet included); ``bad_checksum`` complete packets whose checksum failed;
    ``truncated`` packets cut short, seen as a bad checksum with another header inside,
    or discarded by :meth:`flush` (an inter-byte gap) or an impossible LEN field.
    """

    def __init__(self, protocol: int, kind: Kind) -> None:
        if protocol not in (1, 2):
            raise FramingError(f"unknown protocol {protocol}")
        self.protocol = protocol
        self.kind: Kind = kind
        self._header = P1_HEADER if protocol == 1 else P2_HEADER
        self._buf = bytearray()
        self.packets = 0
        self.junk_bytes = 0
        self.bad_checksum = 0
        self.truncated = 0
        self.foreign = 0

    @property
    def pending(self) -> int:
        """Bytes held waiting for the rest of a packet."""
        return len(self._buf)

    def flush(self) -> int:
        """Drop a partial packet (the line went quiet); returns the bytes dropped."""
        n = len(self._buf)
        if n:
            if self._buf.startswith(self._header):
                self.truncated += 1
            self.junk_bytes += n
            self._buf.clear()
        return n

    def feed(self, data: bytes | bytearray | memoryview) -> list[Packet]:
        """Add received bytes; return every packet completed by them, in order."""
        self._buf += data
        out: list[Packet] = []
        while self._next(out):
            pass
        return out

    def _skip(self, n: int) -> None:
        self.junk_bytes += n
        del self._buf[:n]

    def _keep_header_prefix(self) -> None:
        # Keep a trailing partial header; everything before it is junk.
        buf, hdr = self._buf, self._header
        for k in range(min(len(hdr) - 1, len(buf)), 0, -1):
            if buf.endswith(hdr[:k]):
                self._skip(len(buf) - k)
                return
        self._skip(len(buf))

    def _next(self, out: list[Packet]) -> bool:
        """Try to take one packet off the buffer; False when more bytes are needed."""
        buf = self._buf
        i = buf.find(self._header)
        if i < 0:
            self._keep_header_prefix()
            return False
        if i:
            self._skip(i)
        if self.protocol == 1:
            if len(buf) < 4:
                return False
            dxl_id, length = buf[2], buf[3]
            if dxl_id == 0xFF or length < 2:
                self._skip(1)
                return True
            total = length + 4
        else:
            if len(buf) < 7:
                return False
            dxl_id, length = buf[4], buf[5] | buf[6] << 8
            if dxl_id in (0xFD, 0xFF) or length < 3 or length + 7 > P2_MAX_LENGTH:
                if length + 7 > P2_MAX_LENGTH:
                    self.truncated += 1
                self._skip(1)
                return True
            total = length + 7
        if len(buf) < total:
            return False
        frame = bytes(buf[:total])
        try:
            pkt = decode(frame, self.protocol, self.kind)
        except ChecksumError:
            if frame.find(self._header, 1) >= 0:
                self.truncated += 1
            else:
                self.bad_checksum += 1
            self._skip(1)
            return True
        except FramingError:
            self._skip(1)
            return True
        del buf[:total]
        if isinstance(pkt, Status) != (self.kind == "status"):
            self.foreign += 1
            return True
        self.packets += 1
        out.append(pkt)
        return True
