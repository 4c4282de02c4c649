"""The host's end of the link, in its own process: 50 Hz sender, reader, faults, reconnection.

It runs apart from the navigator because the navigator's solvers hold Python's GIL for
milliseconds at a time, which a thread's 20 ms deadlines cannot survive (measured: p99 jitter
7.5 ms as a thread during `mjnav run`). The parent (`mjnav.plants.serial.SerialPlant`)
writes the wheel set-points into shared memory and reads what arrives from a queue.

Every 20 ms on absolute deadlines (``next += period``) a Command carries the current
set-points, or zero while the link is stale or down; between deadlines the port is waited on
(``select`` where it has a file descriptor, 0.5 ms polls for ``loop://``/``socket://``) so
frames are timestamped as they arrive (and decoded at once, unless a send is due within
5 ms: a damaged frame's repair can take milliseconds, so it waits until after the send).
Telemetry older than ``stale_after`` is a ``link_stale`` event; older than ``timeout``, or a
port error, a ``link_fault``: the port is closed and reopened with back-off (0.1 s doubling to
2 s) until ``link_reconnected``. On stop a zero Command is sent before the port closes.
"""

from __future__ import annotations

import contextlib
import math
import select
import signal
import time
from typing import Any

import numpy as np

from mjnav.config import SerialConfig
from mjnav.link import protocol as p
from mjnav.link.framelog import FrameLog
from mjnav.link.timing import (
    PERIOD,
    WARMUP,
    exit_with_parent,
    period_stats,
    realtime_priority,
)

BACKOFF = (0.1, 2.0)  # [s] first and largest reconnection delay
DECODE_GUARD = 0.005  # [s] bytes read closer than this to a send deadline wait until after it


def open_url(url: str):
    import serial

    port = serial.serial_for_url(url, baudrate=115200, timeout=0, write_timeout=0.05)
    with contextlib.suppress(Exception):
        port.reset_input_buffer()
    port.write(b"\x00")  # cut off whatever partial frame the other end holds
    return port


def _fileno(port) -> int | None:
    try:
        return port.fileno()
    except Exception:
        return None


class LinkIO:
    def __init__(self, url: str, sc: SerialConfig, setpoint, reset, stop, out) -> None:
        self.url, self.stale_after, self.timeout = url, sc.stale_after, sc.timeout
        self.fec = sc.fec
        self.frame_log = FrameLog(sc.frame_log or None)
        self.setpoint, self.stop, self.out = setpoint, stop, out
        self.reset = reset  # shared [request counter, x, y, theta]: send a SimReset
        self.reset_done = 0.0
        self.port: Any = None
        self.fd: int | None = None
        self.decoder = p.StreamDecoder(fec=self.fec)
        self.rejects = [0, 0, 0, 0]  # crc, framing, corrected, recovered of replaced decoders
        self.frames = 0
        self.seq = 0
        self.sent: dict[int, float] = {}
        self.send_times: list[float] = []
        self.rtts: list[float] = []
        self.last_echo: int | None = None
        self.last_rx = time.monotonic()
        self.pending: list[tuple[bytes, float]] = []  # read, not yet decoded: (bytes, read time)
        self.healthy = False
        self.stale = True
        self.faults = 0
        self.reconnects = 0
        self.vehicle: p.LinkStats | None = None
        self.scans = 0

    def event(self, name: str, **kw: Any) -> None:
        self.out.put(("event", {"event": name, "wall": time.monotonic(), **kw}))

    def health(self) -> None:
        self.out.put(("health", self.healthy and not self.stale))

    def connect(self, first: bool) -> bool:
        try:
            self.port = open_url(self.url)
        except Exception as exc:
            if first:
                self.out.put(("open_failed", f"{exc}"))
            return False
        self.fd = _fileno(self.port)
        dec = self.decoder
        for i, n in enumerate((dec.crc_rejects, dec.framing_rejects, dec.corrected, dec.recovered)):
            self.rejects[i] += n
        self.frames += dec.frames
        self.decoder = p.StreamDecoder(fec=self.fec)
        self.pending.clear()  # bytes of the old connection
        self.last_rx = time.monotonic()
        self.healthy, self.stale = True, True  # zero command until telemetry flows
        if not first:
            self.reconnects += 1
            self.event("link_reconnected", url=self.url)
        self.out.put(("reconnected" if not first else "opened", None))
        self.health()
        return True

    def fault(self, why: str) -> None:
        self.faults += 1
        self.healthy = False
        self.event("link_fault", reason=why)
        self.health()
        with contextlib.suppress(Exception):
            self.port.close()
        self.port, self.fd = None, None

    def run(self) -> None:
        if not self.connect(first=True):
            return
        next_t = time.monotonic()
        backoff = BACKOFF[0]
        while not self.stop.is_set():
            if self.port is None:
                time.sleep(backoff)
                if self.connect(first=False):
                    next_t = time.monotonic()
                else:
                    backoff = min(2 * backoff, BACKOFF[1])
                continue
            now = time.monotonic()
            try:
                if now >= next_t:
                    self.send(now)
                    next_t += PERIOD
                    if time.monotonic() - next_t > PERIOD:  # a period late: no burst
                        next_t = time.monotonic() + PERIOD
                    self.decode_pending()
                    self.check(now)
                    continue
                if self.fd is not None:
                    select.select([self.fd], [], [], next_t - now)
                else:
                    time.sleep(min(next_t - now, 0.0005))
                data = self.port.read(self.port.in_waiting or 0)
                if data:
                    t_read = time.monotonic()
                    self.pending.append((data, t_read))
                    if next_t - t_read > DECODE_GUARD:  # repairing a frame can take ms: never
                        self.decode_pending()  # while a send is due
                    backoff = BACKOFF[0]
            except Exception as exc:
                self.fault(f"{type(exc).__name__}: {exc}")
        if self.port is not None:
            with contextlib.suppress(Exception):  # zero command on shutdown
                self.write(p.Command(self.seq, time.monotonic(), 0.0, 0.0))
                self.port.flush()
                self.port.close()
        self.frame_log.close()
        self.out.put(("summary", self.summary()))

    def write(self, msg: p.Message) -> None:
        self.port.write(p.encode(msg, self.fec))
        self.frame_log.tx(msg)

    def send(self, now: float) -> None:
        ok = self.healthy and not self.stale
        left, right = (float(self.setpoint[0]), float(self.setpoint[1])) if ok else (0.0, 0.0)
        seq = self.seq
        self.seq = (seq + 1) & 0xFFFF
        self.sent[seq] = now
        if len(self.sent) > 512:
            self.sent.pop(next(iter(self.sent)))
        self.send_times.append(now)
        if self.reset[0] != self.reset_done:  # simulation only (docs/protocol.md)
            self.reset_done = self.reset[0]
            x, y, th = self.reset[1], self.reset[2], self.reset[3]
            self.write(p.SimReset(self.seq, now, x, y, th))
            self.seq = (self.seq + 1) & 0xFFFF
        self.write(p.Command(seq, now, left, right))

    def decode_pending(self) -> None:
        pending, self.pending = self.pending, []
        for data, t_read in pending:
            self.receive(data, t_read)

    def receive(self, data: bytes, now: float) -> None:
        for msg in self.decoder.feed(data):
            self.frame_log.rx(msg)
            if isinstance(msg, p.Telemetry):
                rtt = None
                if msg.echo_seq in self.sent and msg.echo_seq != self.last_echo:
                    rtt = now - self.sent[msg.echo_seq]
                    self.rtts.append(rtt)
                self.last_echo = msg.echo_seq
                self.last_rx = now
                if self.stale:
                    self.stale = False
                    self.event("link_fresh")
                    self.health()
                self.out.put(("tel", msg, rtt, self.decoder.frames + self.frames))
            elif isinstance(msg, p.SimTruth):
                self.out.put(("truth", msg))
            elif isinstance(msg, p.Scan):
                self.scans += 1
                self.out.put(("scan", msg, now))
            elif isinstance(msg, p.LinkStats):
                self.vehicle = msg

    def check(self, now: float) -> None:
        age = now - self.last_rx
        if age > self.stale_after and not self.stale:
            self.stale = True
            self.event("link_stale", age=age)
            self.health()
        if age > self.timeout:
            self.fault(f"no telemetry for {age:.3f} s")

    def summary(self) -> dict[str, Any]:
        host = period_stats(self.send_times[WARMUP:])  # the same window as the vehicle's
        rtt = np.asarray(self.rtts) if self.rtts else np.array([math.nan])
        vs, dec = self.vehicle, self.decoder
        return {
            "url": self.url,
            "frames": dec.frames + self.frames,
            "crc_rejects": dec.crc_rejects + self.rejects[0],
            "framing_rejects": dec.framing_rejects + self.rejects[1],
            "fec": self.fec,
            "fec_corrected": dec.corrected + self.rejects[2],
            "fec_recovered": dec.recovered + self.rejects[3],
            "commands_sent": len(self.send_times),
            "scans": self.scans,
            "host_period_mean_ms": 1e3 * host["period_mean"],
            "host_period_p99_jitter_ms": 1e3 * host["period_p99_jitter"],
            "rtt_mean_ms": 1e3 * float(np.mean(rtt)),
            "rtt_p99_ms": 1e3 * float(np.percentile(rtt, 99)),
            "vehicle_period_mean_ms": 1e3 * vs.period_mean if vs else math.nan,
            "vehicle_period_p99_jitter_ms": 1e3 * vs.period_p99_jitter if vs else math.nan,
            "vehicle_frames": vs.frames if vs else 0,
            "vehicle_rejects": (vs.crc_rejects + vs.framing_rejects) if vs else 0,
            "vehicle_watchdog_trips": vs.watchdog_trips if vs else 0,
            "faults": self.faults,
            "reconnects": self.reconnects,
        }


def run_link(url: str, sc: SerialConfig, setpoint, reset, stop, out, parent: int) -> None:
    """Entry point of the link process (multiprocessing, spawn); it dies with ``parent``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the parent stops us (zero command)
    tie = exit_with_parent(parent)
    io = LinkIO(url, sc, setpoint, reset, stop, out)
    io.event("link_priority", granted=realtime_priority(), parent_tie=tie)
    io.run()
