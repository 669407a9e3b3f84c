"""Dynamixel codec: reference vectors (section 7.1 / 8.1), stuffing, stream finder."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.devices.dynamixel.codec import (
    BROADCAST_ID,
    P2_MAX_LENGTH,
    Inst,
    Instruction,
    PacketFinder,
    Status,
    crc16,
    decode,
    encode_instruction,
    encode_status,
    parse_bulk_read,
    parse_read,
    parse_sync_write,
    read_params,
    stuff,
    sync_write_params,
    unstuff,
    write_params,
)
from laserturret.errors import ChecksumError, FramingError


def h(s: str) -> bytes:
    return bytes.fromhex(s)


def le(v: int, n: int) -> bytes:
    return v.to_bytes(n, "little")


# (packet, wire bytes) from the reference, Protocol 1.0.
P1_INSTRUCTIONS = [
    (Instruction(1, 1, Inst.PING), "ff ff 01 02 01 fb"),
    (Instruction(1, 1, Inst.READ, read_params(1, 43, 1)), "ff ff 01 04 02 2b 01 cc"),
    (Instruction(1, BROADCAST_ID, Inst.WRITE, write_params(1, 3, b"\x01")),
     "ff ff fe 04 03 03 01 f6"),
    (Instruction(1, 1, Inst.REG_WRITE, write_params(1, 30, le(500, 2))),
     "ff ff 01 05 04 1e f4 01 e2"),
    (Instruction(1, BROADCAST_ID, Inst.ACTION), "ff ff fe 02 05 fa"),
    (Instruction(1, BROADCAST_ID, Inst.SYNC_WRITE, sync_write_params(
        1, 30, 4, {0: le(0x010, 2) + le(0x150, 2), 1: le(0x220, 2) + le(0x360, 2)})),
     "ff ff fe 0e 83 1e 04 00 10 00 50 01 01 20 02 60 03 67"),
    (Instruction(1, BROADCAST_ID, Inst.BULK_READ, h("00 02 01 1e 02 02 24")),
     "ff ff fe 09 92 00 02 01 1e 02 02 24 1d"),
    (Instruction(1, 1, Inst.WRITE, write_params(1, 30, le(512, 2))),
     "ff ff 01 05 03 1e 00 02 d6"),
    (Instruction(1, 1, Inst.WRITE, write_params(1, 24, b"\x01")), "ff ff 01 04 03 18 01 de"),
    (Instruction(1, BROADCAST_ID, Inst.SYNC_WRITE, sync_write_params(
        1, 30, 4, {1: h("00 02 00 02"), 2: h("00 08 00 02")})),
     "ff ff fe 0e 83 1e 04 01 00 02 00 02 02 00 08 00 02 3d"),
    (Instruction(1, 1, Inst.READ, read_params(1, 36, 2)), "ff ff 01 04 02 24 02 d2"),
    (Instruction(1, 1, Inst.WRITE, write_params(1, 16, b"\x01")), "ff ff 01 04 03 10 01 e6"),
]
P1_STATUSES = [
    (Status(1, 1, 0), "ff ff 01 02 00 fc"),
    (Status(1, 1, 0, b"\x20"), "ff ff 01 03 00 20 db"),
]
P2_INSTRUCTIONS = [
    (Instruction(2, 1, Inst.PING), "ff ff fd 00 01 03 00 01 19 4e"),
    (Instruction(2, BROADCAST_ID, Inst.PING), "ff ff fd 00 fe 03 00 01 31 42"),
    (Instruction(2, 1, Inst.READ, read_params(2, 132, 4)),
     "ff ff fd 00 01 07 00 02 84 00 04 00 1d 15"),
    (Instruction(2, 1, Inst.WRITE, write_params(2, 116, le(512, 4))),
     "ff ff fd 00 01 09 00 03 74 00 00 02 00 00 ca 89"),
    (Instruction(2, BROADCAST_ID, Inst.SYNC_WRITE, sync_write_params(
        2, 116, 4, {1: le(150, 4), 2: le(170, 4)})),
     "ff ff fd 00 fe 11 00 83 74 00 04 00 01 96 00 00 00 02 aa 00 00 00 82 87"),
    (Instruction(2, 1, Inst.ACTION), "ff ff fd 00 01 03 00 05 02 ce"),
    (Instruction(2, 1, Inst.REBOOT), "ff ff fd 00 01 03 00 08 2f 4e"),
    (Instruction(2, 1, Inst.WRITE, write_params(2, 116, le(2048, 4))),
     "ff ff fd 00 01 09 00 03 74 00 00 08 00 00 42 89"),
    (Instruction(2, BROADCAST_ID, Inst.SYNC_WRITE, sync_write_params(
        2, 116, 4, {1: le(2048, 4), 2: le(4095, 4)})),
     "ff ff fd 00 fe 11 00 83 74 00 04 00 01 00 08 00 00 02 ff 0f 00 00 2f c0"),
    (Instruction(2, 1, Inst.WRITE, write_params(2, 64, b"\x01")),
     "ff ff fd 00 01 06 00 03 40 00 01 db 66"),
]
P2_STATUSES = [
    (Status(2, 1, 0, le(1030, 2) + b"\x26"), "ff ff fd 00 01 07 00 55 00 06 04 26 65 5d"),
    (Status(2, 1, 0), "ff ff fd 00 01 04 00 55 00 a1 0c"),
]
ALL = ([(p, w, "instruction") for p, w in P1_INSTRUCTIONS + P2_INSTRUCTIONS]
       + [(p, w, "status") for p, w in P1_STATUSES + P2_STATUSES])


def _encode(pkt: Instruction | Status) -> bytes:
    return encode_status(pkt) if isinstance(pkt, Status) else encode_instruction(pkt)


@pytest.mark.parametrize(("pkt", "wire", "kind"), ALL)
def test_reference_vectors_encode_and_decode(pkt: Instruction | Status, wire: str,
                                             kind: str) -> None:
    assert _encode(pkt).hex(" ") == wire
    assert decode(h(wire), pkt.protocol, kind) == pkt  # type: ignore[arg-type]


def test_p2_read_reply_vector_decodes() -> None:
    # read ID1 addr 132 len 4 -> status with 4 data bytes (reference 8.1, CRC 8c c0).
    frame = encode_status(Status(2, 1, 0, h("a6 00 00 00")))
    assert frame[-2:] == h("8c c0")


def test_crc16_check_value() -> None:
    # CRC-16/BUYPASS check value of "123456789".
    assert crc16(b"123456789") == 0xFEE8


@pytest.mark.parametrize(("pkt", "wire", "kind"), ALL)
def test_every_corrupted_byte_of_a_vector_is_rejected(pkt: Instruction | Status, wire: str,
                                                       kind: str) -> None:
    frame = h(wire)
    for i in range(len(frame)):
        for flip in (0x01, 0x80, 0xFF):
            bad = bytearray(frame)
            bad[i] ^= flip
            finder = PacketFinder(pkt.protocol, kind)  # type: ignore[arg-type]
            assert finder.feed(bytes(bad)) == [], (i, flip)
            finder.flush()
            assert finder.junk_bytes > 0


def test_stuffing_inserts_fd_and_roundtrips() -> None:
    assert stuff(h("01 ff ff fd 02")) == h("01 ff ff fd fd 02")
    pkt = Instruction(2, 1, Inst.WRITE, write_params(2, 200, h("ff ff fd 00")))
    wire = encode_instruction(pkt)
    assert h("ff ff fd fd 00") in wire
    assert wire[5] | wire[6] << 8 == len(wire) - 7  # LEN counts the stuffed bytes
    assert decode(wire, 2, "instruction") == pkt


def test_unstuffed_payload_from_the_sdk_is_accepted() -> None:
    # The SDK transmits without stuffing (reference 9.4 #3): LEN and CRC over raw bytes.
    region = bytes((Inst.REG_WRITE,)) + write_params(2, 200, h("ff ff fd 00"))
    head = h("ff ff fd 00 01") + le(len(region) + 2, 2) + region
    frame = head + le(crc16(head), 2)
    assert decode(frame, 2, "instruction") == Instruction(
        2, 1, Inst.REG_WRITE, write_params(2, 200, h("ff ff fd 00")))


def test_decode_errors_are_specific() -> None:
    with pytest.raises(ChecksumError):
        decode(h("ff ff 01 02 01 fa"), 1, "instruction")
    with pytest.raises(FramingError):
        decode(h("ff ff 01 03 01 fb"), 1, "instruction")
    with pytest.raises(ChecksumError):
        decode(h("ff ff fd 00 01 03 00 01 19 4f"), 2, "instruction")


def test_parameter_parsers() -> None:
    assert parse_read(2, read_params(2, 132, 4)) == (132, 4)
    assert parse_sync_write(1, sync_write_params(1, 30, 2, {1: b"ab", 2: b"cd"})) == (
        30, 2, {1: b"ab", 2: b"cd"})
    assert parse_bulk_read(1, h("00 02 01 1e 02 02 24")) == [(1, 30, 2), (2, 36, 2)]
    with pytest.raises(FramingError):
        parse_sync_write(1, h("1e 02 01 00"))


def test_finder_counts_truncated_packet_and_recovers_the_next() -> None:
    good = encode_instruction(Instruction(1, 1, Inst.PING))
    cut = encode_instruction(Instruction(1, 2, Inst.READ, read_params(1, 36, 2)))[:-3]
    finder = PacketFinder(1, "instruction")
    assert finder.feed(cut + good + good) == [Instruction(1, 1, Inst.PING)] * 2
    assert finder.truncated == 1


def test_finder_flush_counts_a_partial_packet() -> None:
    finder = PacketFinder(2, "status")
    assert finder.feed(h("ff ff fd 00 01 07 00 55")) == []
    assert finder.flush() == 8
    assert finder.truncated == 1


def test_finder_p2_skips_foreign_kind() -> None:
    finder = PacketFinder(2, "status")
    echo = encode_instruction(Instruction(2, 1, Inst.PING))
    reply = encode_status(Status(2, 1, 0, b"\x37\x01\x29"))
    assert finder.feed(echo + reply) == [Status(2, 1, 0, b"\x37\x01\x29")]
    assert finder.foreign == 1


# --- hypothesis ------------------------------------------------------------------------

protocols = st.sampled_from([1, 2])
ids = st.integers(0, 0xFC)
params = st.binary(max_size=40)


@st.composite
def instructions(draw: st.DrawFn) -> Instruction:
    return Instruction(draw(protocols), draw(ids), draw(st.sampled_from(list(Inst)).filter(
        lambda i: i != Inst.STATUS)), draw(params))


@st.composite
def streams(draw: st.DrawFn) -> tuple[int, list[Instruction]]:
    protocol = draw(protocols)
    pkts = draw(st.lists(instructions(), min_size=1, max_size=5))
    return protocol, [Instruction(protocol, p.dxl_id, p.instruction, p.params) for p in pkts]


@settings(max_examples=60, deadline=None)
@given(streams(), st.data())
def test_split_anywhere_and_junk_between(stream: tuple[int, list[Instruction]],
                                         data: st.DataObject) -> None:
    protocol, pkts = stream
    # Junk without 0xFF cannot form a header, so every packet must come through.
    junk = st.binary(max_size=8).map(lambda b: bytes(x & 0x7F for x in b))
    wire = b"".join(data.draw(junk) + encode_instruction(p) for p in pkts) + data.draw(junk)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=6)))
    finder = PacketFinder(protocol, "instruction")
    got = []
    for a, b in zip([0, *cuts], [*cuts, len(wire)], strict=True):
        got += finder.feed(wire[a:b])
    assert got == pkts
    assert finder.bad_checksum == 0


@settings(max_examples=60, deadline=None)
@given(instructions(), st.data())
def test_each_corrupted_byte_never_yields_the_packet(pkt: Instruction,
                                                     data: st.DataObject) -> None:
    wire = encode_instruction(pkt)
    i = data.draw(st.integers(0, len(wire) - 1))
    flip = data.draw(st.integers(1, 255))
    bad = bytearray(wire)
    bad[i] ^= flip
    finder = PacketFinder(pkt.protocol, "instruction")
    # The follower must differ from the damaged packet, or "pkt not in got" would test
    # the follower (a PING to 7 damaged in its header is one).
    follower_pkt = Instruction(pkt.protocol, 8 if pkt.dxl_id == 7 else 7, Inst.PING)
    follower = encode_instruction(follower_pkt)
    # A corrupted LEN may claim up to the longest packet: send enough after it.
    got = finder.feed(bytes(bad)) + finder.feed(follower * (P2_MAX_LENGTH // len(follower) + 2))
    assert pkt not in got
    # The stream resynchronises: the packets after the damaged one come through.
    assert follower_pkt in got


def test_unstuff_inverts_stuff() -> None:
    for raw in (b"", h("ff ff fd"), h("ff ff fd ff ff fd 00"), h("ff ff ff fd")):
        assert unstuff(stuff(raw)) == raw
