"""The MuJoCo vehicle: the diffbot of models/diffbot driven through its own firmware loop.

One control period of `MujocoPlant.step`:

1. the command ``u = [v, omega]`` gets the body and wheel limits (`wheel_limited`) and, with
   ``disturbance.enters = "velocity"``, the disturbance draw of this period added to it, the
   same draw and the same place as the kinematic plant (there it is the applied velocity, here
   the set-point the vehicle then tries to follow);
2. eqs. 49-50 inverted give the wheel rim speeds ``v_r, v_l = v +- b omega`` and the wheel
   set-points ``v_r / r, v_l / r`` [rad/s] (``brake=True``: both zero);
3. every ``wheel_loop_period`` (50 Hz) the firmware reads the wheel encoders (``jointpos``
   sensors), differences them into wheel speeds and runs a PI loop per wheel that sets the
   motor torque, limited to the motors' ``ctrlrange`` (conditional integration: anti-windup);
4. physics runs at the model's 2 ms timestep; moving obstacles and the target (mocap bodies)
   follow `mjnav.world.World` every physics step;
5. ``disturbance.enters = "state"``: the draw times the control period is added to the
   position at the end of the period (the free joint is moved), as in the kinematic plant.

Ground truth comes from the simulation by name (``robot/base``, ``robot/root``, ...):
``PlantState.velocity`` is the body's true (v, omega) at the end of the period (the kinematic
plant's is the applied one; the set-point with the disturbance is ``info["setpoint"]``). A
collision is a contact between the robot's collision geoms and an obstacle or wall geom,
checked every wheel-loop period. The state's ``wheel_angle`` is the encoders [rad] (LIDAR
odometry) and ``wheel_slip`` the per-wheel slip (rim minus ground speed) [m/s]; ``info`` also
carries the geometric footprint check of the kinematic plant (``footprint_collided``) for
comparison, wheel set-points and encoder speeds [rad/s], torques [N m] and the gyro.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjnav.config import Config, LidarConfig, MujocoConfig, RobotConfig
from mjnav.disturbance import Disturbance
from mjnav.errors import ConfigError
from mjnav.plants.base import Plant
from mjnav.plants.kinematic import applied_command, wheel_setpoints
from mjnav.sensing.base import Sensors
from mjnav.sim import mujoco
from mjnav.sim.world_model import WorldModel, build_world, robot_name
from mjnav.types import PlantState, clip_float

_SOURCE = "plant.kind = mujoco"
_TOL = 1e-9
ROBOT, OBSTACLE = 1, 2  # `MujocoPlant._geom_kind` codes


def _whole_multiple(value: float, period: float) -> int:
    n = round(value / period)
    return n if n >= 1 and abs(n * period - value) <= _TOL * max(1.0, value) else 0


def check_config(
    cfg: Config, wm: WorldModel | None = None, source: str | None = None
) -> WorldModel:
    """Reject a configuration the MuJoCo vehicle cannot run, with the key that is wrong;
    ``source`` names the scenario in the message.

    Returns the compiled world (built here when not given).
    """
    where = f"{source} (plant.kind = {cfg.plant.kind})" if source else _SOURCE
    mj = cfg.plant.mujoco
    wm = wm or build_world(cfg)
    ts = float(wm.model.opt.timestep)
    if not _whole_multiple(mj.wheel_loop_period, ts):
        raise ConfigError(
            where,
            "plant.mujoco.wheel_loop_period",
            mj.wheel_loop_period,
            f"must be a whole multiple of the physics timestep {ts} s",
        )
    if not _whole_multiple(cfg.loop.control_period, mj.wheel_loop_period):
        raise ConfigError(
            where,
            "loop.control_period",
            cfg.loop.control_period,
            "the MuJoCo vehicle needs a whole multiple of its wheel-loop period "
            f"plant.mujoco.wheel_loop_period = {mj.wheel_loop_period} s",
        )
    for key, ours, model_value, what in (
        ("robot.half_track", cfg.robot.half_track, wm.half_track, "wheel centres at +-b"),
        ("robot.radius", cfg.robot.radius, wm.footprint_radius, "footprint geom radius"),
    ):
        if abs(ours - model_value) > 1e-6:
            raise ConfigError(
                where,
                key,
                ours,
                f"the MuJoCo diffbot has {model_value:g} m ({what}, models/diffbot); allowed: "
                f"{model_value:g}",
            )
    return wm


def _sign(x: float) -> float:
    """``np.sign`` of one float (NaN for NaN: unequal to every sign, as NumPy's)."""
    return 1.0 if x > 0 else -1.0 if x < 0 else 0.0 if x == 0 else x


@dataclass
class FrameLog:
    """Snapshots of the simulation at video frame times, for rendering after the run."""

    fps: float
    times: list[float]
    qpos: list[np.ndarray]
    mocap_pos: list[np.ndarray]
    next_t: float = 0.0

    def capture(self, t: float, data: mujoco.MjData) -> None:
        while t >= self.next_t - 1e-9:
            self.times.append(self.next_t)
            self.qpos.append(data.qpos.copy())
            self.mocap_pos.append(data.mocap_pos.copy())
            self.next_t = len(self.times) / self.fps


class MujocoPlant(Plant):
    """The diffbot in the scenario's MuJoCo world, behind the `Plant` interface.

    ``world_model`` is the compiled world (`mjnav.sim.world_model.build_world`), checked
    against the configuration by `check_config`; ``mujoco`` the firmware's wheel loop.
    """

    name = "mujoco"
    HELD_TICKS = 25  # wheel periods (0.5 s at 50 Hz) out of the integral band clear it

    def __init__(
        self,
        world_model: WorldModel,
        robot: RobotConfig,
        mujoco_cfg: MujocoConfig,
        control_period: float,
        disturbance: Disturbance,
    ) -> None:
        self.robot = robot
        self.disturbance = disturbance
        self.wm = world_model
        self.world = self.wm.world
        self.model = self.wm.model
        self.data = mujoco.MjData(self.model)
        self.dt = control_period
        m, mj = self.model, mujoco_cfg
        self.timestep = float(m.opt.timestep)
        self.substeps = _whole_multiple(mj.wheel_loop_period, self.timestep)
        self.ticks = _whole_multiple(self.dt, mj.wheel_loop_period)
        self.period = self.substeps * self.timestep  # [s] wheel loop
        self.kp, self.ki = mj.kp, mj.ki
        self.i_band = mj.integral_band / self.wm.wheel_radius  # [rad/s]
        self.b, self.r = self.wm.half_track, self.wm.wheel_radius
        # named look-ups, resolved once
        self._base = m.body(robot_name("base")).id
        root = m.joint(robot_name("root"))
        self._root_q, self._root_v = int(root.qposadr[0]), int(root.dofadr[0])
        wheels = ("left_wheel", "right_wheel")
        self._wheel_v = np.array([int(m.joint(robot_name(w)).dofadr[0]) for w in wheels])
        self._enc = np.array(
            [int(m.sensor(robot_name(s)).adr[0]) for s in ("left_encoder", "right_encoder")]
        )
        self._gyro = int(m.sensor(robot_name("gyro")).adr[0])
        acts = [m.actuator(robot_name(a)) for a in ("left_motor", "right_motor")]
        self._act = np.array([a.id for a in acts])
        self.torque_max = np.array([float(a.ctrlrange[1]) for a in acts])
        self._home = m.key(robot_name("home")).id
        self._obstacle_geoms = self.wm.obstacle_geoms
        self._robot_geoms = self.wm.robot_collision_geoms
        # per geom id: ROBOT, OBSTACLE or 0 (the contact test is a lookup, not a search)
        self._geom_kind = np.zeros(m.ngeom, dtype=np.int8)
        self._geom_kind[self._robot_geoms] = ROBOT
        self._geom_kind[self._obstacle_geoms] = OBSTACLE
        self._geom_kinds = self._geom_kind.tolist()
        self._moving = self.world.has_moving
        self.frames: FrameLog | None = None
        self._n = 0  # physics steps since reset
        # the firmware's state per wheel (left, right), Python floats (`wheel_tick`)
        self._enc_i = [int(i) for i in self._enc]
        self._act_i = [int(i) for i in self._act]
        self._torque_max = [float(v) for v in self.torque_max]
        self._enc_prev = [0.0, 0.0]
        self._integral = [0.0, 0.0]
        self._out_of_band = [0, 0]  # wheel periods spent outside the band
        self._wheel_meas = [0.0, 0.0]

    # ------------------------------------------------------------------ interface

    def record_frames(self, fps: float) -> None:
        """Keep a snapshot at every 1/fps [s] of simulated time (for `mjnav.study.video`)."""
        self.frames = FrameLog(fps, [], [], [])

    @property
    def t(self) -> float:
        return round(self._n * self.timestep, 9)

    def reset(self, pose: np.ndarray) -> PlantState:
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, self._home)
        x, y, th = (float(p) for p in pose)
        q = self._root_q
        d.qpos[q : q + 2] = (x, y)
        d.qpos[q + 3 : q + 7] = (np.cos(th / 2), 0.0, 0.0, np.sin(th / 2))
        self.wm.set_mocap(d, 0.0)
        mujoco.mj_forward(m, d)
        self._n = 0
        self._integral[:] = [0.0, 0.0]
        self._enc_prev[:] = d.sensordata[self._enc].tolist()
        self._wheel_meas[:] = [0.0, 0.0]
        if self.frames is not None:
            self.record_frames(self.frames.fps)
            self.frames.capture(0.0, d)
        return self._state(np.zeros(2), np.zeros(2), False, [])

    def step(self, u: np.ndarray, brake: bool = False) -> PlantState:
        noise = self.disturbance.sample()  # drawn every step: same stream as the kinematic
        body = applied_command(u, brake, self.robot, noise, self.disturbance.enters)
        setpoint = wheel_setpoints(body, self.b, self.r)  # (left, right) rad/s
        touched: set[int] = set()
        for _ in range(self.ticks):
            self.wheel_tick(setpoint)
            touched |= self.obstacle_contacts()
        if self.disturbance.enters == "state" and not brake:
            q = self._root_q
            self.data.qpos[q : q + 2] += noise * self.dt
            mujoco.mj_forward(self.model, self.data)
            touched |= self.obstacle_contacts()
        info = {"disturbance": noise.tolist()}
        return self._state(setpoint, body, bool(touched), sorted(touched), info)

    def close(self) -> None:
        pass

    def sensors(
        self, lidar: LidarConfig, beacon_noise: tuple[float, float], rng: np.random.Generator
    ) -> Sensors:
        """The raycast LIDAR on the diffbot's ``lidar`` site and the target beacon, sharing
        ``rng`` (the sensing stream)."""
        from mjnav.sensing.lidar import Beacon, Lidar

        return Sensors(
            Lidar(self.model, self.data, lidar, rng),
            Beacon(self.model, self.data, beacon_noise, rng),
            wheel_radius=self.wm.wheel_radius,
            half_track=self.wm.half_track,
        )

    # ------------------------------------------------------------------ internals

    def wheel_tick(self, setpoint: np.ndarray) -> None:
        """One period of the firmware: encoders -> speeds -> PI -> torque, then physics."""
        self.firmware(setpoint)
        m, d = self.model, self.data
        if not self._moving and self.frames is None:
            mujoco.mj_step(m, d, self.substeps)
            self._n += self.substeps
            return
        if self._moving:  # paths are straight at constant speed within one wheel period
            xy0 = d.mocap_pos[:, :2].copy()
            xy1 = self.wm.mocap_xy((self._n + self.substeps) * self.timestep)
        for s in range(self.substeps):
            if self._moving:
                d.mocap_pos[:, :2] = xy0 + (s + 1) / self.substeps * (xy1 - xy0)
            mujoco.mj_step(m, d)
            self._n += 1
            if self.frames is not None:
                self.frames.capture(self._n * self.timestep, d)

    def firmware(self, setpoint: np.ndarray) -> None:
        """The firmware's period before physics: encoders -> speeds -> PI -> motor torques.

        Per wheel in Python floats (two wheels: NumPy's cost per call was most of the tick),
        each operation the one NumPy's elementwise form makes (`firmware_numpy`, tested)."""
        sd = self.data.sensordata
        period, i_band, kp, ki = self.period, self.i_band, self.kp, self.ki
        tm, held = self._torque_max, self.HELD_TICKS
        prev, integral, out = self._enc_prev, self._integral, self._out_of_band
        meas = self._wheel_meas
        tau = [0.0, 0.0]
        for w in (0, 1):
            enc = sd.item(self._enc_i[w])
            meas[w] = (enc - prev[w]) / period
            prev[w] = enc
            sp = float(setpoint[w])
            err = sp - meas[w]
            # an integral held outside the band (integral separation) can balance the P term
            # and keep the wheel off its set-point for good (seen: wheels turning at 0.3 rad/s
            # for a minute under a zero set-point): a wheel held out of the band for
            # HELD_TICKS, or a zero set-point (a stop), clears its integral
            out[w] = out[w] + 1 if abs(err) > i_band else 0
            if out[w] > held or sp == 0.0:
                integral[w] = 0.0
            raw = kp * err + ki * integral[w]
            # (NumPy's clip with array bounds treats a tie of zeros otherwise; the bounds
            # here, +-torque and +-torque / ki, are never zero)
            t = clip_float(raw, -tm[w], tm[w])
            # conditional integration: not while saturated, unless the error unwinds the
            # integral, and only near the set-point (integral separation: the wheel is an
            # integrating plant, an integral wound up while the speed rises would have to be
            # paid back by overshoot)
            if (raw == t or _sign(err) != _sign(integral[w])) and abs(err) <= i_band:
                integral[w] = integral[w] + err * period
            if ki > 0:
                lim = tm[w] / ki
                integral[w] = clip_float(integral[w], -lim, lim)
            tau[w] = t
        ctrl = self.data.ctrl
        ctrl[self._act_i[0]] = tau[0]
        ctrl[self._act_i[1]] = tau[1]

    def firmware_numpy(self, setpoint: np.ndarray) -> None:
        """`firmware` in NumPy, per wheel at once (the reference it is held equal to)."""
        d = self.data
        enc = d.sensordata[self._enc].copy()
        wheel_meas = (enc - np.array(self._enc_prev)) / self.period
        err = setpoint - wheel_meas
        out = np.where(np.abs(err) > self.i_band, np.array(self._out_of_band) + 1, 0)
        clear = (out > self.HELD_TICKS) | (setpoint == 0.0)
        integral = np.where(clear, 0.0, np.array(self._integral))
        raw = self.kp * err + self.ki * integral
        tau = np.clip(raw, -self.torque_max, self.torque_max)
        grow = ((raw == tau) | (np.sign(err) != np.sign(integral))) & (np.abs(err) <= self.i_band)
        integral = np.where(grow, integral + err * self.period, integral)
        if self.ki > 0:
            lim = self.torque_max / self.ki
            integral = np.clip(integral, -lim, lim)
        self._enc_prev[:] = enc.tolist()
        self._wheel_meas[:] = wheel_meas.tolist()
        self._out_of_band[:] = [int(v) for v in out]
        self._integral[:] = integral.tolist()
        d.ctrl[self._act] = tau

    def obstacle_contacts(self) -> set[int]:
        """Obstacle and wall geoms the robot touches now (a few contacts: read in Python)."""
        d = self.data
        n = d.ncon
        if n == 0:
            return set()
        kind = self._geom_kinds  # per geom id (negative ids index from the end, as NumPy's)
        out: set[int] = set()
        for g0, g1 in d.contact.geom[:n].tolist():
            k0, k1 = kind[g0], kind[g1]
            if k0 == ROBOT and k1 == OBSTACLE:
                out.add(g1)
            elif k1 == ROBOT and k0 == OBSTACLE:
                out.add(g0)
        return out

    def obstacle_contacts_numpy(self) -> set[int]:
        """`obstacle_contacts` in NumPy (the reference)."""
        d = self.data
        if d.ncon == 0:
            return set()
        pairs = d.contact.geom[: d.ncon]
        kind = self._geom_kind[pairs]
        obs = kind == OBSTACLE
        hit = ((kind[:, 0] == ROBOT) & obs[:, 1]) | ((kind[:, 1] == ROBOT) & obs[:, 0])
        if not hit.any():
            return set()
        return {int(g) for g in pairs[hit][obs[hit]]}

    @property
    def wheel_speed(self) -> np.ndarray:
        """[rad/s] (left, right) wheel speeds the firmware measured in its last period."""
        return np.array(self._wheel_meas)

    def encoder_angles(self) -> np.ndarray:
        """[rad] (left, right) wheel encoder angles now."""
        return self.data.sensordata[self._enc].copy()

    def gyro_z(self) -> float:
        """[rad/s] the gyro's yaw rate now."""
        return float(self.data.sensordata[self._gyro + 2])

    def body_velocity(self) -> tuple[float, float, float]:
        """[m/s, m/s, rad/s] forward, lateral and yaw rate of the base frame (ground truth)."""
        d = self.data
        rot = d.xmat[self._base].reshape(3, 3)
        lin = d.qvel[self._root_v : self._root_v + 3]  # world frame
        ang = rot @ d.qvel[self._root_v + 3 : self._root_v + 6]  # body frame -> world
        return float(lin @ rot[:, 0]), float(lin @ rot[:, 1]), float(ang[2])

    def pose(self) -> np.ndarray:
        """[m, m, rad] ground-truth pose of the base frame."""
        d = self.data
        x, y = d.xpos[self._base, :2].tolist()  # (Python floats: the same arithmetic)
        qw, qx, qy, qz = d.xquat[self._base].tolist()
        th = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))  # (NumPy's: libm)
        return np.array([x, y, th])

    def _state(
        self,
        setpoint: np.ndarray,
        body_setpoint: np.ndarray,
        collided: bool,
        contacts: list[int],
        info: dict | None = None,
    ) -> PlantState:
        d = self.data
        pose = self.pose()
        v, lateral, w = self.body_velocity()
        wheel = d.qvel[self._wheel_v]
        ground = np.array([v - self.b * w, v + self.b * w])  # rim speed the floor sees
        clearance, _ = self.world.clearance(pose[:2], self.t)
        out = {
            **(info or {}),
            "setpoint": body_setpoint.tolist(),  # [m/s, rad/s] incl. velocity disturbance
            "wheel_setpoint": setpoint.tolist(),  # [rad/s] (left, right)
            "wheel_speed": list(self._wheel_meas),  # [rad/s] encoder-measured
            "wheel_torque": d.ctrl[self._act].tolist(),  # [N m]
            "lateral_speed": lateral,  # [m/s] sideways skid of the base
            "gyro_z": float(d.sensordata[self._gyro + 2]),  # [rad/s]
            "contacts": [self.wm.geom_label(g) for g in contacts],
            "footprint_collided": bool(clearance < self.robot.radius),
        }
        return PlantState(
            self.t,
            pose,
            np.array([v, w]),
            collided,
            wheel_angle=d.sensordata[self._enc].copy(),  # [rad] encoders (odometry)
            wheel_slip=wheel * self.r - ground,  # [m/s] rim minus ground, per wheel
            info=out,
        )
