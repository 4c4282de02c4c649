"""The mjnav serial link, protocol version 2 (docs/protocol.md): pure encode and decode.

A frame on the wire is ``COBS(whiten(RS(payload + CRC16))) + 0x00`` (`mjnav.link.fec`:
Reed-Solomon with ``fec`` parity bytes and PN9 whitening), or ``COBS(payload + CRC16) + 0x00``
with ``fec = 0``; the payload is a 4-byte header (version, message type, sequence number) and
a fixed-size little-endian body per type. The CRC is CRC-16/CCITT-FALSE
(``binascii.crc_hqx(payload, 0xFFFF)``), big-endian. Nothing here touches a port: `encode`
turns a message into bytes, `decode_frame` turns one frame (without its 0x00 delimiter) back
into a message or raises a `ProtocolError` subclass, and `StreamDecoder` cuts a byte stream at
0x00, repairs what the FEC can repair, and counts what it rejects.
"""

from __future__ import annotations

import binascii
import contextlib
import struct
from dataclasses import dataclass, field, fields

from mjnav.link import fec as fec_

VERSION = 2
FEC = 24  # [bytes] Reed-Solomon parity per frame by default: corrects 12 damaged bytes
MAX_FRAME = 1024  # [bytes] longest encoded frame; longer runs are dropped as framing errors
ENCODER_CPR = 4096  # [counts/rev] encoder counts per wheel revolution on the wire
RANGE_UNIT = 0.001  # [m] one LIDAR range count; 0 means no return

# status flags (Telemetry.status)
WATCHDOG_TRIPPED = 0x01  # motors stopped: no valid command for the watchdog time
MOTOR_FAULT = 0x02
SIM_ONLY = 0x80  # the sender is the emulator and sends SimTruth (never a real vehicle)


class ProtocolError(Exception):
    """A frame that is not a valid protocol-version-2 message."""


class FramingError(ProtocolError):
    """COBS decoding failed, or the frame is empty or longer than MAX_FRAME."""


class CrcError(ProtocolError):
    """The CRC-16 does not match the payload."""


class UncorrectableError(ProtocolError):
    """More damaged bytes than the frame's Reed-Solomon parity corrects."""


class MessageError(ProtocolError):
    """Wrong protocol version, unknown message type or a body of the wrong length."""


# ---------------------------------------------------------------------------- messages


@dataclass(frozen=True)
class Command:
    """Host -> vehicle: wheel speed set-points [rad/s] (left, right); feeds the watchdog."""

    seq: int
    t_host: float  # [s] host clock when sent (echoed back for the round-trip time)
    left: float  # [rad/s]
    right: float  # [rad/s]


@dataclass(frozen=True)
class Heartbeat:
    """Host -> vehicle: the host is alive. Does not feed the motor watchdog."""

    seq: int
    t_host: float  # [s]


@dataclass(frozen=True)
class SimReset:
    """Host -> emulator. SIMULATION ONLY: restart the simulation with the robot at a pose and
    the world's clock at zero (a run's start); a real vehicle ignores it."""

    seq: int
    t_host: float  # [s]
    x: float  # [m]
    y: float  # [m]
    theta: float  # [rad]


@dataclass(frozen=True)
class Telemetry:
    """Vehicle -> host, every wheel-loop period (50 Hz)."""

    seq: int
    t_vehicle: float  # [s] vehicle clock
    echo_seq: int  # sequence number of the last valid Command (0xFFFF: none yet)
    echo_t_host: float  # [s] its t_host
    enc_left: int  # [counts] ENCODER_CPR per revolution, wraps as int32
    enc_right: int
    speed_left: float  # [rad/s] encoder-measured wheel speed
    speed_right: float
    gyro_z: float  # [rad/s]
    status: int  # WATCHDOG_TRIPPED | MOTOR_FAULT | SIM_ONLY


@dataclass(frozen=True)
class SimTruth:
    """Vehicle -> host. SIMULATION ONLY: the emulator's ground truth, for logging and collision
    checks; a real vehicle never sends it and the host never steers by it."""

    seq: int
    t_vehicle: float  # [s]
    x: float  # [m]
    y: float  # [m]
    theta: float  # [rad]
    v: float  # [m/s]
    omega: float  # [rad/s]
    collided: bool


@dataclass(frozen=True)
class LinkStats:
    """Vehicle -> host, once a second: what the vehicle saw of the host's commands."""

    seq: int
    frames: int  # valid frames received
    crc_rejects: int
    framing_rejects: int  # framing and message errors
    period_mean: float  # [s] mean interval between Commands
    period_p99_jitter: float  # [s] 99th percentile of |interval - 20 ms|
    period_count: int  # intervals measured
    watchdog_trips: int


@dataclass(frozen=True)
class Scan:
    """Vehicle -> host: one LIDAR scan, ranges in RANGE_UNIT counts (0: no return)."""

    seq: int
    t_vehicle: float  # [s]
    angle_min: float  # [rad] first beam, body frame
    angle_inc: float  # [rad]
    ranges: tuple[int, ...] = field(default=())


Message = Command | Heartbeat | SimReset | Telemetry | SimTruth | LinkStats | Scan

# type code, struct of the body (after the 4-byte header, without seq)
_BODIES: dict[type, tuple[int, struct.Struct]] = {
    Command: (0x01, struct.Struct("<dff")),
    Heartbeat: (0x02, struct.Struct("<d")),
    SimReset: (0x03, struct.Struct("<dfff")),
    Telemetry: (0x10, struct.Struct("<dHdiifffB")),
    SimTruth: (0x11, struct.Struct("<dfffffB")),
    LinkStats: (0x12, struct.Struct("<IIIddII")),
    Scan: (0x20, struct.Struct("<dffH")),  # followed by H ranges
}
_BY_CODE = {code: (cls, st) for cls, (code, st) in _BODIES.items()}
_FIELDS = {cls: tuple(f.name for f in fields(cls))[1:] for cls in _BODIES}  # after seq
_HEADER = struct.Struct("<BBH")  # version, type, seq


# ---------------------------------------------------------------------------- COBS


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result has no 0x00 byte."""
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of `cobs_encode`; raises FramingError on a malformed block."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise FramingError("0x00 inside a COBS frame")
        end = i + code
        if end > n:
            raise FramingError("COBS block runs past the end of the frame")
        block = data[i + 1 : end]
        if 0 in block:
            raise FramingError("0x00 inside a COBS frame")
        out += block
        i = end
        if code < 255 and i < n:
            out.append(0)
    return bytes(out)


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE."""
    return binascii.crc_hqx(data, 0xFFFF)


# ---------------------------------------------------------------------------- encode / decode


def _seq(seq: int) -> int:
    if not 0 <= seq <= 0xFFFF:
        raise ValueError(f"seq {seq}: must be in [0, 65535]")
    return seq


def encode_payload(msg: Message) -> bytes:
    """Header and body: the message's fields after ``seq``, in their declared order, packed
    by the type's struct (a Scan's ranges follow its fixed part)."""
    if type(msg) not in _BODIES:
        raise TypeError(f"not a protocol message: {msg!r}")
    code, st = _BODIES[type(msg)]
    head = _HEADER.pack(VERSION, code, _seq(msg.seq))
    if isinstance(msg, Scan):
        r = msg.ranges
        return (
            head
            + st.pack(msg.t_vehicle, msg.angle_min, msg.angle_inc, len(r))
            + struct.pack(f"<{len(r)}H", *r)
        )
    return head + st.pack(*(getattr(msg, name) for name in _FIELDS[type(msg)]))


def _fec(fec: int) -> int:
    if not 0 <= fec <= 64 or fec % 2:
        raise ValueError(f"fec {fec}: must be an even number of parity bytes in [0, 64]")
    return fec


def encode(msg: Message, fec: int = FEC) -> bytes:
    """One frame on the wire, with its trailing 0x00 delimiter; ``fec`` parity bytes per
    255-byte Reed-Solomon block (0: no FEC, the plain COBS + CRC frame)."""
    payload = encode_payload(msg)
    raw = payload + crc16(payload).to_bytes(2, "big")
    if _fec(fec):
        raw = fec_.whiten(fec_.rs_encode(raw, fec))
    frame = cobs_encode(raw)
    if len(frame) > MAX_FRAME:
        raise ValueError(f"message encodes to {len(frame)} bytes > MAX_FRAME {MAX_FRAME}")
    return frame + b"\x00"


def decode_payload(payload: bytes) -> Message:
    if len(payload) < _HEADER.size:
        raise MessageError(f"payload of {len(payload)} bytes is shorter than the header")
    version, code, seq = _HEADER.unpack_from(payload)
    if version != VERSION:
        raise MessageError(f"protocol version {version}, expected {VERSION}")
    if code not in _BY_CODE:
        raise MessageError(f"unknown message type 0x{code:02x}")
    cls, st = _BY_CODE[code]
    body = payload[_HEADER.size :]
    if cls is Scan:
        if len(body) < st.size:
            raise MessageError("Scan body too short")
        t, a0, da, n = st.unpack_from(body)
        if len(body) != st.size + 2 * n:
            raise MessageError(f"Scan of {n} ranges with a body of {len(body)} bytes")
        return Scan(seq, t, a0, da, struct.unpack_from(f"<{n}H", body, st.size))
    if len(body) != st.size:
        raise MessageError(f"{cls.__name__} body of {len(body)} bytes, expected {st.size}")
    f = st.unpack(body)
    if cls is SimTruth:
        return SimTruth(seq, *f[:6], collided=bool(f[6]))
    return cls(seq, *f)


def frame_length(cls: type, fec: int = FEC) -> int | None:
    """Encoded length (without the delimiter) of a fixed-size message type; None for Scan."""
    if cls is Scan:
        return None
    n = _HEADER.size + _BODIES[cls][1].size + 2 + fec
    return n + 1  # COBS adds one code byte to a block shorter than 254 bytes


def decode_frame(frame: bytes, fec: int = FEC) -> Message:
    """One frame without its 0x00 delimiter -> a message; raises a ProtocolError subclass."""
    return _decode(frame, fec)[0]


def _decode(frame: bytes, fec: int) -> tuple[Message, int]:
    """(message, bytes the FEC corrected)."""
    if not frame:
        raise FramingError("empty frame")
    if len(frame) > MAX_FRAME:
        raise FramingError(f"frame of {len(frame)} bytes > MAX_FRAME {MAX_FRAME}")
    frame = bytes(frame)
    if not _fec(fec):
        raw, fixed = cobs_decode(frame), 0
    else:
        raw, fixed = _correct(frame, fec)
    if len(raw) < 3:
        raise FramingError(f"frame of {len(raw)} bytes cannot hold a payload and a CRC")
    payload, crc = raw[:-2], int.from_bytes(raw[-2:], "big")
    if crc16(payload) != crc:
        raise CrcError(f"CRC 0x{crc:04x} != 0x{crc16(payload):04x}")
    return decode_payload(payload), fixed


def _correct(frame: bytes, fec: int) -> tuple[bytes, int]:
    """The Reed-Solomon data of a FEC frame. The codeword is the COBS-decoded frame; if that
    fails (a code byte was hit) or does not correct, ``frame[1:]`` is: for a frame shorter
    than 255 bytes it is the codeword with each 0x00 replaced by its code byte, i.e. with as
    many extra damaged bytes as the codeword has zeros, which whitening makes rare."""
    candidates, why = [], "COBS"
    try:
        candidates.append(cobs_decode(frame))
    except FramingError as exc:
        why = f"{exc}"
    if len(frame) <= 254 and frame[1:] not in candidates:
        candidates.append(frame[1:])
    for code in candidates:
        try:
            data, fixed = fec_.rs_decode(fec_.whiten(code), fec)
        except (fec_.FecError, ValueError) as exc:
            why = f"{exc}"
            continue
        return data, fixed
    raise UncorrectableError(why)


_PN9_TYPE = fec_.pn9(2)[1]  # the whitening byte over the header's type


@dataclass
class StreamDecoder:
    """Cuts a byte stream into frames at 0x00 and decodes them; never raises.

    A bad frame is counted (``crc_rejects``: CRC mismatch or uncorrectable by the FEC;
    ``framing_rejects``: framing and message errors) and dropped; the next 0x00
    resynchronises. Bytes before the first delimiter after a (re)start are a partial frame
    and are dropped as one framing reject. With FEC (``fec`` > 0) damage is repaired where it
    can be: ``corrected`` counts frames whose bytes the Reed-Solomon code fixed, and
    ``recovered`` frames read from a piece that failed on its own: two frames run together
    because their delimiter was hit (cut where the first one's type says it ends), or a frame
    cut in two by a byte turned into 0x00 (joined with the failed piece before it). A piece
    that fails is counted as a reject even if a frame is later recovered from it.
    """

    fec: int = FEC
    frames: int = 0
    crc_rejects: int = 0
    framing_rejects: int = 0
    corrected: int = 0
    recovered: int = 0
    last_error: str = ""
    _buf: bytearray = field(default_factory=bytearray)
    _overflow: bool = False
    _failed: bytes = b""  # the last piece that failed on its own

    def __post_init__(self) -> None:
        _fec(self.fec)
        lengths = {frame_length(cls, self.fec): code for cls, (code, _) in _BODIES.items()}
        self._lengths = {n: c for n, c in lengths.items() if n is not None}
        self._length_of = {c: n for n, c in self._lengths.items()}

    def feed(self, data: bytes) -> list[Message]:
        out: list[Message] = []
        for chunk_end, part in _split(data):
            if self._overflow:
                if chunk_end:
                    self._overflow = False
                    self._buf.clear()
                continue
            self._buf += part
            if len(self._buf) > MAX_FRAME:
                self._reject(FramingError(f"no delimiter within {MAX_FRAME} bytes"))
                self._buf.clear()
                self._overflow = not chunk_end
                continue
            if not chunk_end:
                continue
            frame = bytes(self._buf)
            self._buf.clear()
            if not frame:
                continue  # back-to-back delimiters: a sender may flush with an extra 0x00
            out += self._piece(frame)
        return out

    def _piece(self, frame: bytes) -> list[Message]:
        try:
            msg = self._accept(frame)
        except ProtocolError as exc:
            self._reject(exc)
        else:
            self._failed = b""
            return [msg]
        if not self.fec:
            return []
        failed, self._failed = self._failed, frame
        joined = failed + b"\x01" + frame  # the 0x00 that cut it: one more damaged byte
        if failed and len(joined) in self._lengths:
            with contextlib.suppress(ProtocolError):
                msg = self._accept(joined)
                self._failed = b""
                self.recovered += 1
                return [msg]
        return self._unmerge(frame, depth=2)

    def _unmerge(self, frame: bytes, depth: int) -> list[Message]:
        """Frames in a piece where a hit delimiter ran two (or more) together."""
        if depth == 0 or len(frame) <= min(self._lengths, default=0) + 1:
            return []
        n = self._length_hint(frame)
        # the first frame's type byte says where to cut; if it was hit too, cut only where
        # the rest is a whole frame (a few decodes, not one per length: the link's sender
        # waits while this runs)
        cuts = (
            [n] if n else [m for m in sorted(self._lengths) if len(frame) - m - 1 in self._lengths]
        )
        for n in cuts:
            if len(frame) <= n + 1:
                continue
            try:
                head = self._accept(frame[:n])
            except ProtocolError:
                continue
            self.recovered += 1
            tail = frame[n + 1 :]
            try:
                rest = [self._accept(tail)]
                self.recovered += 1
            except ProtocolError:
                rest = self._unmerge(tail, depth - 1)
            self._failed = b""
            return [head, *rest]
        return []

    def _length_hint(self, frame: bytes) -> int | None:
        """The encoded length the first frame's (whitened, uncorrected) header announces."""
        if len(frame) < 3:
            return None
        code = frame[2] ^ _PN9_TYPE  # frame[1:] is the codeword; its byte 1 the type
        return self._length_of.get(code)

    def _accept(self, frame: bytes) -> Message:
        msg, fixed = _decode(frame, self.fec)
        self.frames += 1
        self.corrected += fixed > 0
        return msg

    def _reject(self, exc: ProtocolError) -> None:
        if isinstance(exc, CrcError | UncorrectableError):
            self.crc_rejects += 1
        else:
            self.framing_rejects += 1
        self.last_error = f"{type(exc).__name__}: {exc}"


def _split(data: bytes) -> list[tuple[bool, bytes]]:
    """(ends_with_delimiter, bytes) pieces of ``data``."""
    parts = bytes(data).split(b"\x00")
    return [(True, p) for p in parts[:-1]] + [(False, parts[-1])]
