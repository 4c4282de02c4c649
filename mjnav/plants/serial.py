"""The vehicle over a 50 Hz serial link (docs/protocol.md), behind the `Plant` interface.

A link process (`mjnav.link.host`) owns the port (``serial.serial_for_url``: a device path, a
pty, ``loop://``, ``socket://host:port``), sends the current wheel set-points every 20 ms on
absolute deadlines and forwards what arrives. `step` writes new set-points (eqs. 49-50
inverted, like the MuJoCo plant; the velocity disturbance is added here, on the command) and
returns at the control loop's own absolute deadline ``t0 + k * control_period`` with the latest
telemetry, so the navigator sees the same step times as in simulation (``PlantState.t`` is
``k * control_period``; the host clock is ``info["link_time"]``, deadlines missed because the
navigator computed too long are ``info["link_overruns"]``).

Safety (in the link process): telemetry older than ``stale_after`` zeroes the command
(``link_stale``); older than ``timeout``, or a port error (cable pulled), is a ``link_fault``
and the port is reopened with back-off until ``link_reconnected``; a zero command is sent on
`close` (also on Ctrl-C). The vehicle's own watchdog stops it 200 ms after the last Command.
A Telemetry with MOTOR_FAULT set is a ``motor_fault`` event, and the set-points stay zero
until the vehicle clears it (``motor_fault_cleared``).

The pose (run record, collisions) comes from SimTruth, the emulator's simulation-only message;
without it (a real vehicle) the pose is NaN and the navigator must localise: with
``sensing.kind = lidar`` the particle filter runs here on the link's encoders and scans
(`link_lidar`, `mjnav.sensing.remote`).
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import queue
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.config import Config, LidarConfig, RobotConfig, SerialConfig, config_to_dict
from mjnav.disturbance import Disturbance
from mjnav.errors import UserError
from mjnav.link import protocol as p
from mjnav.link.host import run_link
from mjnav.link.timing import PERIOD
from mjnav.plants.base import Plant
from mjnav.plants.kinematic import applied_command, wheel_setpoints
from mjnav.sensing.base import Sensors
from mjnav.sensing.lidar import SITE as LIDAR_SITE
from mjnav.sensing.remote import LinkLidar
from mjnav.sim.world_model import WorldModel, robot_name
from mjnav.types import PlantState


class Emulator:
    """``mjnav vehicle-sim --pty`` as a child process; stops it on `stop`."""

    def __init__(
        self,
        cfg: Config,
        *,
        link: Path | None = None,
        log: Path | None = None,
        extra: tuple[str, ...] = (),
    ) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="mjnav-vehicle-"))
        cfg_file = self.dir / "config.json"
        cfg_file.write_text(json.dumps(config_to_dict(cfg)))
        self.log = log or self.dir / "vehicle.log"
        cmd = [sys.executable, "-m", "mjnav.plants.vehicle_sim", "--pty", "--config", str(cfg_file)]
        cmd += ["--log", str(self.log), "--exit-with-parent", *extra]
        if link is not None:
            cmd += ["--link", str(link)]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"}
        )
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if not line.startswith("pty "):
            self.stop()
            raise UserError(f"vehicle-sim did not start (exit {self.proc.poll()})")
        self.port = str(link) if link is not None else line.split(" ", 1)[1].strip()

    def stop(self, timeout: float = 5.0) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout:
            self.proc.stdout.close()

    def events(self) -> list[dict[str, Any]]:
        if not self.log.exists():
            return []
        return [json.loads(line) for line in self.log.read_text().splitlines() if line]


@dataclass(frozen=True)
class VehicleGeometry:
    """What the host needs of the vehicle's build: eqs. 49-50 and where its LIDAR sits."""

    wheel_radius: float  # [m]
    half_track: float  # [m] b
    lidar_offset: tuple[float, float]  # [m] LIDAR in the base frame (x forward, y left)


def diffbot_geometry(wm: WorldModel) -> VehicleGeometry:
    """The geometry of models/diffbot, as the emulator's vehicle has it."""
    site = wm.model.site(robot_name(LIDAR_SITE)).id  # the vehicle's LIDAR mount
    offset = (float(wm.model.site_pos[site][0]), float(wm.model.site_pos[site][1]))
    return VehicleGeometry(wm.wheel_radius, wm.half_track, offset)


class SerialPlant(Plant):
    """The vehicle at the other end of a serial link (``url``); ``emulator``, if given, is the
    `Emulator` behind it, which the plant stops on `close`. ``needs_truth``: the navigator
    steers by ground truth, which only the emulator sends (a real vehicle is refused)."""

    name = "serial"

    def __init__(
        self,
        serial_cfg: SerialConfig,
        robot: RobotConfig,
        control_period: float,
        disturbance: Disturbance,
        *,
        url: str,
        geometry: VehicleGeometry,
        emulator: Emulator | None = None,
        needs_truth: bool = True,
    ) -> None:
        self.emulator = emulator
        self._running = False
        if disturbance.active and disturbance.enters == "state":
            self.close()
            raise UserError(
                "disturbance.enters = state: not possible over the link (the vehicle is real); "
                "use velocity"
            )
        self.serial_cfg, self.robot, self.disturbance = serial_cfg, robot, disturbance
        self.needs_truth = needs_truth
        self.b, self.r = geometry.half_track, geometry.wheel_radius
        self.lidar_offset = geometry.lidar_offset
        self._scan: tuple[float, p.Scan, np.ndarray] | None = None
        self._motor_fault = False
        self.dt = control_period
        sc = serial_cfg
        self.timeout = sc.timeout
        self.url = url
        ctx = mp.get_context("spawn")
        self._setpoint = ctx.Array("d", 2, lock=False)
        self._reset = ctx.Array("d", 4, lock=False)  # SimReset request: counter, pose
        self._stop = ctx.Event()
        self._queue = ctx.Queue()
        self._proc = ctx.Process(
            target=run_link,
            args=(url, sc, self._setpoint, self._reset, self._stop, self._queue, os.getpid()),
            name="mjnav-link",
            daemon=True,
        )
        self._proc.start()
        self._running = True
        self._tel: Any = None
        self._truth: Any = None
        self._angle = np.zeros(2)
        self._enc_prev: list[int] | None = None
        self._healthy = False
        self._rtt = math.nan
        self._frames = 0
        self._events: list[dict[str, Any]] = []
        self._collided = False
        self._awaiting = False
        self._summary: dict[str, Any] = {}
        self._k = 0
        self._t0 = time.monotonic()
        self._overruns = 0
        try:
            kind, data = self._get(10.0)
            while kind not in ("opened", "open_failed"):
                kind, data = self._get(10.0)
        except queue.Empty:
            kind, data = "open_failed", "the link process did not answer"
        if kind == "open_failed":
            self.close()
            raise UserError(f"--port {url}: cannot open: {data}")

    # ------------------------------------------------------------------ interface

    def reset(self, pose: np.ndarray) -> PlantState:
        """Zero command; the emulator (SimReset, simulation only) restarts with the robot at
        ``pose`` and the world's clock at zero, so moving obstacles agree with ``t``; a real
        vehicle ignores it and is where it is. Waits for the first telemetry after that."""
        self._set(np.zeros(2))
        x, y, th = (float(v) for v in pose)
        self._reset[1], self._reset[2], self._reset[3] = x, y, th
        self._reset[0] += 1
        self._tel = self._truth = self._enc_prev = None
        self._motor_fault = False
        self._awaiting = True  # until telemetry from after the SimReset arrives
        end = time.monotonic() + 4 * self.timeout
        while not self._ready() and time.monotonic() < end:
            self._drain(end)
        if not self._ready():  # never start a run blind
            self._end_link()
            s = self._summary
            rejects = s.get("crc_rejects", 0) + s.get("framing_rejects", 0)
            hint = (
                f" ({rejects} frames rejected: a damaged line, or a vehicle that does not use "
                f"plant.serial.fec = {self.serial_cfg.fec})"
                if rejects > 1  # the first piece after opening is always a partial frame
                else ""
            )
            raise UserError(
                f"--port {self.url}: no telemetry from the vehicle within {4 * self.timeout:g} s"
                + hint
            )
        if not self._tel.status & p.SIM_ONLY and self.needs_truth:
            self._end_link()  # a real vehicle: there is no ground truth to steer by
            raise UserError(
                f"--sensing truth: the vehicle at --port {self.url} is not the emulator and sends "
                "no ground truth; localise on the host with --sensing lidar"
            )
        self._k, self._t0, self._overruns = 0, time.monotonic(), 0
        self._collided = False
        self._scan = None  # scans from before the run are not this run's
        return self._state(np.zeros(2), np.zeros(2))

    def sensors(
        self, lidar: LidarConfig, beacon_noise: tuple[float, float], rng: np.random.Generator
    ) -> Sensors:
        """The vehicle's LIDAR as its scans arrive over the link (``sensing.kind = lidar``; the
        emulator sends them when its configuration asks for LIDAR sensing); no target sensor
        (no beacon at the far end of a cable: the target is where the map puts it)."""
        return Sensors(
            LinkLidar(lidar, lambda: self._scan, self.lidar_offset),
            None,
            wheel_radius=self.r,
            half_track=self.b,
        )

    def step(self, u: np.ndarray, brake: bool = False) -> PlantState:
        noise = self.disturbance.sample()
        # a motor fault reported by the vehicle: command nothing, as under a brake
        body = applied_command(
            u, brake or self._motor_fault, self.robot, noise, self.disturbance.enters
        )
        setpoint = wheel_setpoints(body, self.b, self.r)
        self._set(setpoint)
        self._collided = False
        self._k += 1
        deadline = self._t0 + self._k * self.dt  # the control loop's absolute deadline
        if time.monotonic() > deadline:
            self._overruns += 1
        self._drain(deadline)
        while time.monotonic() < deadline:
            self._drain(deadline)
        return self._state(setpoint, body, {"disturbance": noise.tolist()})

    def close(self) -> None:
        self._end_link()
        if self.emulator:
            self.emulator.stop()

    def _end_link(self) -> None:
        """Zero command, stop the link process, collect its summary."""
        if not self._running:
            return
        self._running = False
        self._set(np.zeros(2))
        self._stop.set()
        end = time.monotonic() + 3.0
        while not self._summary and time.monotonic() < end and self._proc.is_alive():
            self._drain(min(end, time.monotonic() + 0.1))
        self._drain(time.monotonic() + 0.05)
        self._proc.join(2.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()

    def __del__(self) -> None:  # pragma: no cover - a forgotten close still stops the child
        try:  # noqa: SIM105 - not contextlib: at interpreter exit module globals may be gone
            self.close()
        except Exception:
            pass

    def link_summary(self) -> dict[str, Any]:
        """Both ends' timing and the link counters, for the run record. Ends the link (zero
        command): the loop asks once the episode is over."""
        self._end_link()
        return {**self._summary, "control_overruns": self._overruns}

    # ------------------------------------------------------------------ internals

    def _ready(self) -> bool:
        """Telemetry arrived, and the emulator's SimTruth too if it is the emulator."""
        tel = self._tel
        if tel is None or self._awaiting:
            return False
        return self._truth is not None or not tel.status & p.SIM_ONLY

    def _set(self, setpoint: np.ndarray) -> None:
        self._setpoint[0], self._setpoint[1] = float(setpoint[0]), float(setpoint[1])

    def _get(self, timeout: float):
        return self._queue.get(timeout=max(0.0, timeout))

    def _drain(self, until: float) -> None:
        """Handle what the link process sent, waiting at most until ``until``."""
        try:
            item = self._get(until - time.monotonic())
        except queue.Empty:
            return
        while True:
            self._handle(item)
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return

    def _handle(self, item: tuple) -> None:
        kind = item[0]
        if kind == "tel":
            _, msg, rtt, frames = item
            if self._awaiting and msg.status & p.SIM_ONLY and msg.t_vehicle > 2.5 * PERIOD:
                return  # from before the SimReset
            self._awaiting = False
            enc = [msg.enc_left, msg.enc_right]
            if self._enc_prev is None and self._tel is None:
                self._angle = np.asarray(enc, dtype=float) * (2 * math.pi / p.ENCODER_CPR)
            elif self._enc_prev is not None:  # int32 wrap-safe differences
                d = [
                    (a - b + 2**31) % 2**32 - 2**31
                    for a, b in zip(enc, self._enc_prev, strict=True)
                ]
                self._angle = self._angle + np.asarray(d) * (2 * math.pi / p.ENCODER_CPR)
            self._enc_prev = enc
            self._tel = msg
            fault = bool(msg.status & p.MOTOR_FAULT)
            if fault != self._motor_fault:
                ev = "motor_fault" if fault else "motor_fault_cleared"
                self._events.append({"event": ev, "wall": time.monotonic() - self._t0})
                self._motor_fault = fault
            self._frames = frames
            if rtt is not None:
                self._rtt = rtt
        elif kind == "scan" and not self._awaiting:
            # stamped with the loop's clock, and with the encoders of the Telemetry of the
            # vehicle tick that took it (sent just before it), else the latest
            self._scan = (item[2] - self._t0, item[1], self._angle.copy())
        elif kind == "truth" and not self._awaiting:
            self._truth = item[1]
            self._collided |= item[1].collided
        elif kind == "health":
            self._healthy = item[1]
        elif kind == "event":
            ev = dict(item[1])
            ev["wall"] = ev["wall"] - self._t0
            self._events.append(ev)
        elif kind == "reconnected":
            self._enc_prev = None  # a restarted vehicle counts from zero: keep the odometry
        elif kind == "summary":
            self._summary = item[1]

    def _state(self, setpoint: np.ndarray, body: np.ndarray, info: dict | None = None):
        tel, truth = self._tel, self._truth
        events, self._events = self._events, []
        out = {
            **(info or {}),
            "setpoint": body.tolist(),
            "wheel_setpoint": setpoint.tolist(),
            "wheel_speed": [tel.speed_left, tel.speed_right] if tel else [0.0, 0.0],
            "gyro_z": tel.gyro_z if tel else 0.0,
        }
        record = {
            "link_ok": self._healthy,
            "link_watchdog": bool(tel and tel.status & p.WATCHDOG_TRIPPED),
            "link_motor_fault": self._motor_fault,
            "link_rtt_ms": 1e3 * self._rtt,
            "link_frames": self._frames,
            "link_time": time.monotonic() - self._t0,
            "link_overruns": self._overruns,
        }
        if truth is not None:  # SimTruth: the emulator's ground truth, for the record only
            pose = np.array([truth.x, truth.y, truth.theta], dtype=float)
            vel = np.array([truth.v, truth.omega], dtype=float)
        else:
            pose, vel = np.full(3, np.nan), np.zeros(2)
        return PlantState(
            round(self._k * self.dt, 9),
            pose,
            vel,
            self._collided,
            wheel_angle=self._angle.copy(),
            events=tuple(events),
            record=record,
            info=out,
        )
