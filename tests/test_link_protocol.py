"""The link protocol: pure encode/decode, no port (mjnav/link/protocol.py)."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.link import fec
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


@pytest.mark.parametrize("fec", [0, 16, p.FEC])
@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
def test_round_trip_exact(msg, fec):
    wire = p.encode(msg, fec)
    assert wire[-1] == 0 and 0 not in wire[:-1]
    assert p.decode_frame(wire[:-1], fec) == msg


def test_frame_sizes():
    # header 4 + body + CRC 2 (+ FEC parity), COBS adds 1 (+1 per 254), delimiter 1
    assert len(p.encode(SAMPLES[0], 0)) == 4 + 16 + 2 + 1 + 1
    assert len(p.encode(SAMPLES[3], 0)) == 4 + 39 + 2 + 1 + 1
    assert len(p.encode(SAMPLES[3])) == 4 + 39 + 2 + 24 + 1 + 1 == p.frame_length(p.Telemetry) + 1
    for msg in SAMPLES[:-1]:
        assert len(p.encode(msg)) == p.frame_length(type(msg)) + 1
    scan = p.Scan(0, 0.0, 0.0, 0.0, tuple(range(1, 361)))
    # 742 payload + 2 CRC bytes are 4 Reed-Solomon blocks of <= 231 data + 24 parity bytes;
    # COBS adds 1 to ceil(840 / 254) = 4 code bytes, the delimiter 1
    assert 744 + 4 * 24 + 1 + 1 <= len(p.encode(scan)) <= 744 + 4 * 24 + 4 + 1 <= p.MAX_FRAME
    with pytest.raises(ValueError, match="fec 7: must be an even number"):
        p.encode(SAMPLES[0], 7)


def test_pn9_whitening_sequence_is_the_cc1101_one():
    assert fec.pn9(8) == bytes.fromhex("ffe11d9aed853324")  # TI DN509, data whitening
    data = bytes(range(100))
    assert fec.whiten(fec.whiten(data)) == data


def test_reed_solomon_corrects_half_its_parity():
    rng = random.Random(1)
    data = bytes(rng.randrange(256) for _ in range(45))
    code = bytearray(fec.rs_encode(data, 24))
    for i in rng.sample(range(len(code)), 12):  # 12 damaged bytes anywhere: corrected
        code[i] ^= rng.randrange(1, 256)
    assert fec.rs_decode(bytes(code), 24) == (data, 12)
    with pytest.raises(fec.FecError, match="cannot hold data"):
        fec.rs_decode(bytes(24), 24)


def _frame(msg) -> bytearray:
    return bytearray(p.encode(msg)[:-1])


def test_fec_repairs_a_hit_code_byte_a_hit_delimiter_and_a_byte_turned_zero():
    tel, truth = SAMPLES[3], SAMPLES[4]
    code_hit = _frame(tel)
    code_hit[0] ^= 0x55  # the COBS code byte: COBS decoding fails, frame[1:] is read
    with pytest.raises(p.FramingError):
        p.cobs_decode(bytes(code_hit))
    assert p.decode_frame(bytes(code_hit)) == tel
    dec = p.StreamDecoder()
    # the delimiter between two frames turned into 0x37: one piece, cut where Telemetry ends
    merged = _frame(tel) + b"\x37" + _frame(truth) + b"\x00"
    assert dec.feed(b"\x00" + merged) == [tel, truth]
    assert (dec.recovered, dec.crc_rejects + dec.framing_rejects) == (2, 1)
    # a byte inside a frame turned into 0x00: two pieces, joined again
    cut = _frame(truth)
    cut[20] = 0
    dec = p.StreamDecoder()
    assert dec.feed(b"\x00" + bytes(cut) + b"\x00") == [truth]
    assert dec.recovered == 1
    # without FEC the same damage loses the frames
    plain = p.StreamDecoder(fec=0)
    hit = bytearray(p.encode(tel, 0))
    hit[0] ^= 0x55
    assert plain.feed(b"\x00" + bytes(hit)) == []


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
        p.decode_frame(p.cobs_encode(bytes(payload) + crc), fec=0)
    with pytest.raises(p.FramingError):
        p.decode_frame(b"")
    with pytest.raises(p.FramingError):
        p.decode_frame(b"\x05\x01", fec=0)
    with pytest.raises(p.UncorrectableError):
        p.decode_frame(b"\x05\x01")
    noisy = _frame(SAMPLES[3])
    for i in range(1, 14):  # 13 damaged bytes: one more than 24 parity bytes correct
        noisy[3 * i] ^= 0xA5
    with pytest.raises(p.UncorrectableError):
        p.decode_frame(bytes(noisy))
    bad_version = bytes([1, 1, 0, 0]) + bytes(16)
    frame = p.cobs_encode(bad_version + p.crc16(bad_version).to_bytes(2, "big"))
    with pytest.raises(p.MessageError, match="protocol version 1, expected 2"):
        p.decode_frame(frame, fec=0)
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


@pytest.mark.parametrize(("fec", "delivered"), [(0, (0.0, 0.02)), (p.FEC, (0.95, 1.0))])
def test_ten_percent_corruption_accepts_no_bad_frame(fec, delivered):
    rng = random.Random(5)
    msgs = [
        p.Telemetry(i, i * 0.02, i, i * 0.02, i * 3, -i, 0.1 * i, -0.1, 0.01, 0)
        for i in range(3000)
    ]
    wire = b"".join(p.encode(m, fec) for m in msgs)
    noisy = _flip(wire, rng, 0.10)
    dec = p.StreamDecoder(fec=fec)
    got = dec.feed(noisy)
    sent = {m.seq: p.decode_frame(p.encode(m, fec)[:-1], fec) for m in msgs}  # float32
    assert all(sent.get(m.seq) == m for m in got)  # every accepted frame is one that was sent
    assert delivered[0] <= len(got) / len(msgs) <= delivered[1]
    assert dec.crc_rejects + dec.framing_rejects > 300


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2000), st.sampled_from([0, p.FEC]))
def test_decoder_on_random_bytes_only_frames_or_typed_error(data, fec):
    try:
        msg = p.decode_frame(data, fec)
    except p.ProtocolError:
        pass
    else:
        assert isinstance(msg, p.Message)
    dec = p.StreamDecoder(fec=fec)
    out = dec.feed(data)  # the stream decoder never raises
    assert dec.frames == len(out)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.sampled_from(SAMPLES), min_size=1, max_size=6),
    st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 255)), max_size=30),
    st.sampled_from([0, p.FEC]),
)
def test_decoder_on_mutated_frames(msgs, mutations, fec):
    wire = bytearray(b"".join(p.encode(m, fec) for m in msgs))
    for pos, val in mutations:
        wire[pos % len(wire)] = val
    dec = p.StreamDecoder(fec=fec)
    out = dec.feed(bytes(wire))
    assert all(m in SAMPLES for m in out)  # a mutated frame is rejected, never mis-decoded
    assert len(out) <= len(msgs)
    for frame in bytes(wire).split(b"\x00"):
        try:
            p.decode_frame(frame, fec)
        except p.ProtocolError as exc:
            assert isinstance(
                exc, p.FramingError | p.CrcError | p.MessageError | p.UncorrectableError
            )
