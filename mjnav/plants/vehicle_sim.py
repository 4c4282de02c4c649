"""The vehicle emulator: the MuJoCo diffbot in real time behind the serial protocol.

``mjnav vehicle-sim --pty`` (prints ``pty PATH``) or ``--port PATH``. Every wheel-loop period
(20 ms, absolute deadlines) it runs the firmware's PI wheel loop one period on the latest
Command's wheel set-points (`MujocoPlant.wheel_tick`: the same code as ``--plant mujoco``) and
sends Telemetry and the simulation-only SimTruth; LinkStats once a second. Between deadlines
it waits on the port and timestamps Commands as they arrive (the vehicle end of the period and
jitter numbers). Watchdog: the motors' set-points are zero from the first tick after which the
next would come more than 200 ms after the last valid Command (so at most 200 ms; linorobot2
zeroes them after 200-220 ms), logged with timestamps (JSON lines, ``--log`` or stderr;
clock: ``time.monotonic``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import select
import signal
import sys
import time
import tty
from pathlib import Path
from typing import IO, Any

import numpy as np

from mjnav.config import Config, config_from_dict, load_config
from mjnav.errors import UserError
from mjnav.link import protocol as p
from mjnav.link.framelog import FrameLog
from mjnav.link.timing import (
    NOMINAL,
    PERIOD,
    WARMUP,
    WATCHDOG,
    exit_with_parent,
    period_stats,
    realtime_priority,
)
from mjnav.sensing.remote import message_from_scan


class _FdPort:
    """Raw non-blocking fd (pty master, or an opened device)."""

    def __init__(
        self, fd: int, corrupt: float = 0.0, seed: int | np.random.SeedSequence = 0
    ) -> None:
        self.fd = fd
        self.corrupt = corrupt  # [-] probability that a byte is replaced, both directions
        self.rng = np.random.default_rng(seed)
        os.set_blocking(fd, False)

    def _noise(self, data: bytes) -> bytes:
        if not self.corrupt or not data:
            return data
        b = np.frombuffer(data, dtype=np.uint8).copy()
        hit = self.rng.random(b.size) < self.corrupt
        b[hit] = self.rng.integers(0, 256, int(hit.sum()))
        return b.tobytes()

    def read(self) -> bytes:
        try:
            return self._noise(os.read(self.fd, 4096))
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> bool:
        try:
            os.write(self.fd, self._noise(data))
            return True
        except BlockingIOError:  # nobody reads the other end: drop, as a UART would
            return False

    def close(self) -> None:
        os.close(self.fd)


class VehicleEmulator:
    def __init__(
        self,
        cfg: Config,
        port: _FdPort,
        log: IO[str],
        *,
        fec: int | None = None,
        frame_log: FrameLog | None = None,
        seed: int | np.random.SeedSequence = 0,
    ) -> None:
        from mjnav.disturbance import Disturbance
        from mjnav.plants.mujoco import MujocoPlant, check_config

        self.cfg = cfg
        # the disturbance enters on the host (the set-point it sends), never here
        nodist = Disturbance(
            type(cfg.disturbance)(model="none"), np.random.default_rng(0)
        )  # draws nothing
        self.plant = MujocoPlant(
            check_config(cfg), cfg.robot, cfg.plant.mujoco, cfg.loop.control_period, nodist
        )
        self.plant.reset(np.asarray(cfg.world.start, dtype=float))
        self.lidar = None  # the vehicle's LIDAR, streamed when the host localises from scans
        if cfg.sensing.kind == "lidar":
            from mjnav.sensing.lidar import Lidar

            pl = self.plant
            self.lidar = Lidar(pl.model, pl.data, cfg.sensing.lidar, np.random.default_rng(seed))
        self._scan_t = -math.inf
        self.scans = 0
        self.fault_at = math.inf  # [s] fault injection: the motor driver fails at this time
        self.motor_fault = False
        self.reset_seen = False  # the fault is armed by a run's SimReset, not by start-up time
        self.port = port
        self.log = log
        self.fec = cfg.plant.serial.fec if fec is None else fec
        self.frame_log = frame_log or FrameLog(None)
        self.decoder = p.StreamDecoder(fec=self.fec)
        self.setpoint = np.zeros(2)
        self.last_valid: float | None = None  # monotonic time of the last valid Command
        self.tripped = True  # no command yet: motors stopped
        self.trips = 0
        self.echo_seq, self.echo_t = 0xFFFF, 0.0
        self.arrivals: list[float] = []
        self.seq = 0
        self.overruns = 0
        self.dropped = 0
        self.running = True
        self.parent: int | None = None  # --exit-with-parent: stop when this process is gone

    def log_event(self, event: str, **kw: Any) -> None:
        self.log.write(json.dumps({"t": time.monotonic(), "event": event, **kw}) + "\n")
        self.log.flush()

    def _send(self, msg_cls: type, *fields: Any) -> None:
        self._write(msg_cls(self.seq, *fields))

    def _write(self, msg: p.Message) -> None:
        self.seq = (self.seq + 1) & 0xFFFF
        if not self.port.write(p.encode(msg, self.fec)):
            self.dropped += 1
        self.frame_log.tx(msg)

    def _receive(self, now: float) -> None:
        data = self.port.read()
        for msg in self.decoder.feed(data):
            self.frame_log.rx(msg)
            if isinstance(msg, p.Command):
                if not (math.isfinite(msg.left) and math.isfinite(msg.right)):
                    continue
                self.setpoint = np.array([msg.left, msg.right])
                self.last_valid = now
                self.arrivals.append(now)
                self.echo_seq, self.echo_t = msg.seq, msg.t_host
                if self.tripped and self.trips:
                    self.log_event("watchdog_cleared", seq=msg.seq)
                self.tripped = False
            elif isinstance(msg, p.SimReset):  # simulation only: a run starts
                self.plant.reset(np.array([msg.x, msg.y, msg.theta], dtype=float))
                self.setpoint = np.zeros(2)
                self.motor_fault = False  # a new run (simulation only)
                self.reset_seen = True
                if self.lidar is not None:
                    self.lidar.reset()
                    self._scan_t = -math.inf
                self.log_event("sim_reset", pose=[msg.x, msg.y, msg.theta])

    def tick(self, now: float) -> None:
        if (
            not self.tripped
            and self.last_valid is not None
            and now + PERIOD - self.last_valid > WATCHDOG + 1e-4
        ):  # the next tick would come more than 200 ms after the last valid Command
            self.tripped = True
            self.trips += 1
            self.log_event(
                "watchdog_tripped",
                last_valid_frame=self.last_valid,
                after=now - self.last_valid,
                wheel_speed=self.plant.wheel_speed.tolist(),
            )
        pl = self.plant
        if not self.motor_fault and self.reset_seen and pl.t >= self.fault_at - 1e-9:
            self.motor_fault = True  # a driver fault: the firmware cuts the motors and says so
            self.log_event("motor_fault", sim_time=pl.t)
        stopped = self.tripped or self.motor_fault
        pl.wheel_tick(np.zeros(2) if stopped else self.setpoint)
        collided = bool(pl.obstacle_contacts())
        enc = pl.encoder_angles()
        counts = [_int32(round(a / (2 * math.pi) * p.ENCODER_CPR)) for a in enc]
        status = p.SIM_ONLY | (p.WATCHDOG_TRIPPED if self.tripped else 0)
        status |= p.MOTOR_FAULT if self.motor_fault else 0
        wl, wr = pl.wheel_speed
        self._send(
            p.Telemetry,
            pl.t,
            self.echo_seq,
            self.echo_t,
            counts[0],
            counts[1],
            float(wl),
            float(wr),
            pl.gyro_z(),
            status,
        )
        x, y, th = pl.pose()
        v, _, w = pl.body_velocity()
        self._send(p.SimTruth, pl.t, float(x), float(y), float(th), v, w, collided)
        if self.lidar is not None:
            scan = self.lidar.scan(pl.t)  # a new one at the LIDAR's rate
            if scan.t != self._scan_t:
                self._scan_t = scan.t
                self.scans += 1
                self._write(message_from_scan(scan, self.seq, pl.t))

    def send_stats(self) -> None:
        st = period_stats(self.arrivals[WARMUP:][-3001:])  # the last minute, after warm-up
        dec = self.decoder
        self._send(
            p.LinkStats,
            dec.frames,
            dec.crc_rejects,
            dec.framing_rejects,
            st["period_mean"],
            st["period_p99_jitter"],
            st["period_count"],
            self.trips,
        )

    def run(self, duration: float | None = None) -> None:
        self.port.write(b"\x00")
        t0 = next_t = time.monotonic()
        k = 0
        self.log_event("started", period=PERIOD, watchdog=WATCHDOG, fec=self.fec)
        while self.running and (duration is None or next_t - t0 < duration):
            now = time.monotonic()
            remaining = next_t - now
            if remaining > 0:
                r, _, _ = select.select([self.port.fd], [], [], remaining)
                if r:
                    try:
                        self._receive(time.monotonic())
                    except OSError:  # the host closed its end (EIO): keep running
                        time.sleep(min(remaining, 0.001))
                continue
            self.tick(now)
            k += 1
            if k % 50 == 0:
                self.send_stats()
                if self.parent is not None and os.getppid() != self.parent:
                    self.log_event("parent_gone", parent=self.parent)  # never outlive the host
                    break
            next_t += PERIOD
            if time.monotonic() - next_t > PERIOD:  # more than a period late: skip, no burst
                self.overruns += 1
                next_t = time.monotonic() + PERIOD
        dt = np.diff(np.asarray(self.arrivals)) if len(self.arrivals) > 1 else np.zeros(0)
        late = np.flatnonzero(np.abs(dt - NOMINAL) > 1e-3)
        self.log_event(
            "stopped",
            ticks=k,
            overruns=self.overruns,
            dropped=self.dropped,
            scans=self.scans,
            frames=self.decoder.frames,
            crc_rejects=self.decoder.crc_rejects,
            framing_rejects=self.decoder.framing_rejects,
            fec_corrected=self.decoder.corrected,
            fec_recovered=self.decoder.recovered,
            commands=len(self.arrivals),
            **period_stats(self.arrivals),
            off_by_1ms=[[int(i), float(dt[i])] for i in late[:50]],
        )


def _int32(n: int) -> int:
    return (n + 2**31) % 2**32 - 2**31


def open_pty(link: Path | None) -> tuple[int, int, str]:
    """A pty pair in raw mode; ``link`` (if given) becomes a symlink to the slave's name."""
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    if link is not None:
        tmp = link.with_name(link.name + ".tmp")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(name)
        tmp.replace(link)
    return master, slave, name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="mjnav vehicle-sim", description=(__doc__ or "").split("\n")[0]
    )
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial device path to serve (e.g. /dev/ttyUSB0)")
    where.add_argument("--pty", action="store_true", help="open a pty and print its name")
    ap.add_argument("--link", type=Path, help="with --pty: also make this symlink to the pty")
    ap.add_argument("--scenario", default="paper-static", help="built-in scenario or TOML")
    ap.add_argument("--config", type=Path, help="a resolved config.json (overrides --scenario)")
    ap.add_argument("--log", type=Path, help="JSON-lines event log (default: stderr)")
    ap.add_argument("--duration", type=float, help="[s] stop after this long")
    ap.add_argument(
        "--corrupt",
        type=float,
        default=0.0,
        help="[-] fault injection: probability that a byte is replaced, both directions",
    )
    ap.add_argument(
        "--fec",
        type=int,
        help="[bytes] Reed-Solomon parity per frame, 0 for none (default: the scenario's "
        "plant.serial.fec, 24); the host must use the same",
    )
    ap.add_argument(
        "--motor-fault-at",
        type=float,
        help="[s] fault injection: the motor driver fails at this simulated time after a run's "
        "reset (motors cut, MOTOR_FAULT set); the time before the host's first reset (its "
        "start-up) does not count",
    )
    ap.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the emulator's draws: its LIDAR's noise (sensing.kind = lidar) and the "
        "--corrupt faults, from independent streams",
    )
    ap.add_argument(
        "--frame-log", type=Path, help="JSON-lines capture of every frame sent and accepted"
    )
    ap.add_argument(
        "--exit-with-parent", action="store_true", help="stop when the starting process ends"
    )
    args = ap.parse_args(argv)
    try:
        if args.config is not None:
            try:
                raw = json.loads(args.config.read_text())
            except (OSError, ValueError) as exc:
                raise UserError(f"--config {args.config}: {exc}") from None
            cfg = config_from_dict(raw, str(args.config))
        else:
            cfg = load_config(args.scenario)
        slave = None
        if args.pty:
            fd, slave, name = open_pty(args.link)
        else:
            try:
                fd = os.open(args.port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
            except OSError as exc:
                raise UserError(f"--port {args.port}: {exc.strerror}") from None
            if os.isatty(fd):
                tty.setraw(fd)
            name = args.port
    except UserError as exc:
        print(f"mjnav vehicle-sim: error: {exc}", file=sys.stderr)
        return 2
    log = open(args.log, "a", buffering=1) if args.log else sys.stderr  # noqa: SIM115
    if not 0.0 <= args.corrupt < 1.0:
        print(f"mjnav vehicle-sim: error: --corrupt {args.corrupt}: need [0, 1)", file=sys.stderr)
        return 2
    if args.fec is not None and not (0 <= args.fec <= 64 and args.fec % 2 == 0):
        print(
            f"mjnav vehicle-sim: error: --fec {args.fec}: need an even number in [0, 64]",
            file=sys.stderr,
        )
        return 2
    frames = FrameLog(args.frame_log)
    lidar_seed, noise_seed = np.random.SeedSequence(args.seed).spawn(2)
    emu = VehicleEmulator(
        cfg,
        _FdPort(fd, args.corrupt, noise_seed),
        log,
        fec=args.fec,
        frame_log=frames,
        seed=lidar_seed,
    )
    if args.motor_fault_at is not None:
        emu.fault_at = args.motor_fault_at
    if args.exit_with_parent:
        emu.parent = os.getppid()
        exit_with_parent(emu.parent, quiet=False)  # its stdout: the pty name, read by the host

    def stop(*_: Any) -> None:
        emu.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    emu.log_event("priority", granted=realtime_priority())
    print(f"pty {name}" if args.pty else f"port {name}", flush=True)
    try:
        emu.run(args.duration)
    finally:
        emu.port.close()  # closing the master: the host sees the cable pulled
        frames.close()
        if slave is not None:
            os.close(slave)
        if args.link is not None and args.link.is_symlink():
            args.link.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
