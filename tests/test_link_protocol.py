"""The link protocol: pure encode/decode, no port (mjnav/link/protocol.py)."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.link import protocol as p

SAMPLES = [
    p.Command(7, 12.5, 3.25, -1.5),
    p.Heartbeat(65535, 0.0),
    p.SimReset(9, 1.5, 0.5, -0.25, 3.0),
    p.Telemetry(1, 1.02, 7, 12.5, 4096, -123456, 1.5, -2.0, 0.25, p.SIM_ONLY),
    p.SimTruth(2, 1.02, 1.0, -2.0, 0.5, 0.25, -0.125, True),
    p.LinkStats(3, 1000, 2, 3, 0.02, 0.0005, 999, 1),
    p.Scan(4, 0.1, -3.0, 0.0625, (0, 1, 65535, 1234)),
]


@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip_exact(msg):
    wire = p.encode(msg)
    assert wire[-1] == 0 and 0 not in wire[:-1]
    assert p.decode_frame(wire[:-1]) == msg


def test_frame_sizes():
    # header 4 + body + CRC 2, COBS adds 1 (+1 per 254), delimiter 1
    assert len(p.encode(SAMPLES[0])) == 4 + 16 + 2 + 1 + 1
    assert len(p.encode(SAMPLES[3])) == 4 + 39 + 2 + 1 + 1
    scan = p.Scan(0, 0.0, 0.0, 0.0, tuple(range(1, 361)))
    assert len(p.encode(scan)) <= p.MAX_FRAME


def test_crc_is_ccitt_false():
    assert p.crc16(b"123456789") == 0x29B1


def test_cobs_known_vectors():
    assert p.cobs_encode(b"\x00") == b"\x01\x01"
    assert p.cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    block = bytes(range(1, 256))  # 255 non-zero bytes: a 255 code splits it
    assert p.cobs_decode(p.cobs_encode(block)) == block
    assert p.cobs_encode(block)[0] == 255


def test_typed_errors():
    payload = bytearray(p.encode_payload(SAMPLES[0]))
    crc = p.crc16(bytes(payload)).to_bytes(2, "big")
    payload[5] ^= 0x40  # one flipped bit inside a well-framed frame
    with pytest.raises(p.CrcError):
        p.decode_frame(p.cobs_encode(bytes(payload) + crc))
    with pytest.raises(p.FramingError):
        p.decode_frame(b"")
    with pytest.raises(p.FramingError):
        p.decode_frame(b"\x05\x01")
    bad_version = bytes([2, 1, 0, 0]) + bytes(16)
    frame = p.cobs_encode(bad_version + p.crc16(bad_version).to_bytes(2, "big"))
    with pytest.raises(p.MessageError, match="version 2"):
        p.decode_frame(frame)
    with pytest.raises(ValueError, match="seq 70000"):
        p.encode(p.Heartbeat(70000, 0.0))


def test_stream_resynchronises_after_garbage_and_split_reads():
    wire = b"".join(p.encode(m) for m in SAMPLES)
    dec = p.StreamDecoder()
    stream = b"\x13\x37garbage\x00" + wire  # a sender opens with 0x00
    got = []
    for i in range(0, len(stream), 7):  # arbitrary read sizes
        got += dec.feed(stream[i : i + 7])
    assert got == SAMPLES
    assert dec.frames == len(SAMPLES) and dec.framing_rejects + dec.crc_rejects == 1


def test_stream_overlong_run_is_dropped():
    dec = p.StreamDecoder()
    out = dec.feed(b"\x01" * 5000 + b"\x00" + p.encode(SAMPLES[1]))
    assert out == [SAMPLES[1]]
    assert dec.framing_rejects == 1


def _flip(data: bytes, rng: random.Random, rate: float) -> bytes:
    b = bytearray(data)
    for i in range(len(b)):
        if rng.random() < rate:
            b[i] = rng.randrange(256)
    return bytes(b)


def test_ten_percent_corruption_accepts_no_bad_frame():
    rng = random.Random(5)
    msgs = [
        p.Telemetry(i, i * 0.02, i, i * 0.02, i * 3, -i, 0.1 * i, -0.1, 0.01, 0)
        for i in range(3000)
    ]
    wire = b"".join(p.encode(m) for m in msgs)
    noisy = _flip(wire, rng, 0.10)
    dec = p.StreamDecoder()
    got = dec.feed(noisy)
    sent = {m.seq: p.decode_frame(p.encode(m)[:-1]) for m in msgs}  # float32 on the wire
    assert all(sent.get(m.seq) == m for m in got)  # every accepted frame is one that was sent
    assert 0 < len(got) < len(msgs)
    assert dec.crc_rejects + dec.framing_rejects > 1000


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=2000))
def test_decoder_on_random_bytes_only_frames_or_typed_error(data):
    try:
        msg = p.decode_frame(data)
    except p.ProtocolError:
        pass
    else:
        assert isinstance(msg, p.Message)
    dec = p.StreamDecoder()
    out = dec.feed(data)  # the stream decoder never raises
    assert dec.frames == len(out)


@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.sampled_from(SAMPLES), min_size=1, max_size=6),
    st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), max_size=8),
)
def test_decoder_on_mutated_frames(msgs, mutations):
    wire = bytearray(b"".join(p.encode(m) for m in msgs))
    for pos, val in mutations:
        wire[pos % len(wire)] = val
    dec = p.StreamDecoder()
    out = dec.feed(bytes(wire))
    assert all(m in SAMPLES for m in out)  # a mutated frame is rejected, never mis-decoded
    assert len(out) <= len(msgs)
    for frame in bytes(wire).split(b"\x00"):
        try:
            p.decode_frame(frame)
        except p.ProtocolError as exc:
            assert isinstance(exc, p.FramingError | p.CrcError | p.MessageError)
