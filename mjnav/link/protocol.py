"""The mjnav serial link, protocol version 1 (docs/protocol.md): pure encode and decode.

A frame on the wire is ``COBS(payload + CRC16) + 0x00``; the payload is a 4-byte header
(version, message type, sequence number) and a fixed-size little-endian body per type. The
CRC is CRC-16/CCITT-FALSE (``binascii.crc_hqx(payload, 0xFFFF)``), big-endian. Nothing here
touches a port: `encode` turns a message into bytes, `decode_frame` turns one frame (without
its 0x00 delimiter) back into a message or raises a `ProtocolError` subclass, and
`StreamDecoder` cuts a byte stream at 0x00, counting what it rejects.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, field

VERSION = 1
MAX_FRAME = 1024  # [bytes] longest encoded frame; longer runs are dropped as framing errors
ENCODER_CPR = 4096  # [counts/rev] encoder counts per wheel revolution on the wire
RANGE_UNIT = 0.001  # [m] one LIDAR range count; 0 means no return

# status flags (Telemetry.status)
WATCHDOG_TRIPPED = 0x01  # motors stopped: no valid command for the watchdog time
MOTOR_FAULT = 0x02
SIM_ONLY = 0x80  # the sender is the emulator and sends SimTruth (never a real vehicle)


class ProtocolError(Exception):
    """A frame that is not a valid protocol-version-1 message."""


class FramingError(ProtocolError):
    """COBS decoding failed, or the frame is empty or longer than MAX_FRAME."""


class CrcError(ProtocolError):
    """The CRC-16 does not match the payload."""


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
    code, st = _BODIES[type(msg)]
    head = _HEADER.pack(VERSION, code, _seq(msg.seq))
    if isinstance(msg, Command):
        return head + st.pack(msg.t_host, msg.left, msg.right)
    if isinstance(msg, Heartbeat):
        return head + st.pack(msg.t_host)
    if isinstance(msg, SimReset):
        return head + st.pack(msg.t_host, msg.x, msg.y, msg.theta)
    if isinstance(msg, Telemetry):
        return head + st.pack(
            msg.t_vehicle,
            msg.echo_seq,
            msg.echo_t_host,
            msg.enc_left,
            msg.enc_right,
            msg.speed_left,
            msg.speed_right,
            msg.gyro_z,
            msg.status,
        )
    if isinstance(msg, SimTruth):
        return head + st.pack(
            msg.t_vehicle, msg.x, msg.y, msg.theta, msg.v, msg.omega, int(msg.collided)
        )
    if isinstance(msg, LinkStats):
        return head + st.pack(
            msg.frames,
            msg.crc_rejects,
            msg.framing_rejects,
            msg.period_mean,
            msg.period_p99_jitter,
            msg.period_count,
            msg.watchdog_trips,
        )
    if isinstance(msg, Scan):
        r = msg.ranges
        return (
            head
            + st.pack(msg.t_vehicle, msg.angle_min, msg.angle_inc, len(r))
            + struct.pack(f"<{len(r)}H", *r)
        )
    raise TypeError(f"not a protocol message: {msg!r}")  # pragma: no cover


def encode(msg: Message) -> bytes:
    """One frame on the wire, with its trailing 0x00 delimiter."""
    payload = encode_payload(msg)
    frame = cobs_encode(payload + crc16(payload).to_bytes(2, "big"))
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


def decode_frame(frame: bytes) -> Message:
    """One frame without its 0x00 delimiter -> a message; raises a ProtocolError subclass."""
    if not frame:
        raise FramingError("empty frame")
    if len(frame) > MAX_FRAME:
        raise FramingError(f"frame of {len(frame)} bytes > MAX_FRAME {MAX_FRAME}")
    raw = cobs_decode(bytes(frame))
    if len(raw) < 3:
        raise FramingError(f"frame of {len(raw)} bytes cannot hold a payload and a CRC")
    payload, crc = raw[:-2], int.from_bytes(raw[-2:], "big")
    if crc16(payload) != crc:
        raise CrcError(f"CRC 0x{crc:04x} != 0x{crc16(payload):04x}")
    return decode_payload(payload)


@dataclass
class StreamDecoder:
    """Cuts a byte stream into frames at 0x00 and decodes them; never raises.

    A bad frame is counted (``crc_rejects``, ``framing_rejects``: framing and message errors)
    and dropped; the next 0x00 resynchronises. Bytes before the first delimiter after a
    (re)start are a partial frame and are dropped as one framing reject.
    """

    frames: int = 0
    crc_rejects: int = 0
    framing_rejects: int = 0
    last_error: str = ""
    _buf: bytearray = field(default_factory=bytearray)
    _overflow: bool = False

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
            try:
                out.append(decode_frame(frame))
                self.frames += 1
            except ProtocolError as exc:
                self._reject(exc)
        return out

    def _reject(self, exc: ProtocolError) -> None:
        if isinstance(exc, CrcError):
            self.crc_rejects += 1
        else:
            self.framing_rejects += 1
        self.last_error = f"{type(exc).__name__}: {exc}"


def _split(data: bytes) -> list[tuple[bool, bytes]]:
    """(ends_with_delimiter, bytes) pieces of ``data``."""
    parts = bytes(data).split(b"\x00")
    return [(True, p) for p in parts[:-1]] + [(False, parts[-1])]
