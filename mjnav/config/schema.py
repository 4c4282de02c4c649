"""Configuration: one frozen dataclass per component (the schema of a scenario file).

Every field carries its unit and its allowed range in ``metadata`` (``doc`` and the rules
``gt``, ``ge``, ``lt``, ``le``, ``length``, ``choices``, ``multiple_of``), which
`mjnav.config.load` checks; nothing is clamped or silently replaced. The choices of the
component kinds come from `mjnav.config.kinds`.

A scenario file is a TOML document whose top-level tables are the components below
(``[scenario]``, ``[world]``, ``[robot]``, ``[disturbance]``, ``[plant]``, ``[sensing]``,
``[planner]``, ``[tracker]``, ``[loop]``); every table and key is optional except
``world.start`` and ``world.target``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mjnav.config.kinds import choices


def _f(default: Any, doc: str, **rules: Any) -> Any:
    """A dataclass field with a docstring (unit first) and validation rules."""
    if isinstance(default, list | dict):
        raise TypeError("use a tuple default")
    return field(default=default, metadata={"doc": doc, **rules})


def _nested(cls: type, doc: str) -> Any:
    return field(default_factory=cls, metadata={"doc": doc})


# --------------------------------------------------------------------------- components


@dataclass(frozen=True, kw_only=True)
class ScenarioMeta:
    name: str = _f("custom", "scenario name, shown in listings and run records")
    description: str = _f("", "one line on what the scenario is")
    time_limit: float = _f(
        60.0, "[s] the run stops (unsuccessfully) at this simulated time", gt=0, le=86400
    )


@dataclass(frozen=True, kw_only=True)
class PathConfig:
    """A waypoint path followed at constant speed (moving obstacles and targets)."""

    waypoints: tuple[tuple[float, float], ...] = _f((), "[m] (x, y) points, the first is t=0")
    speed: float = _f(0.0, "[m/s] speed along the path", ge=0, le=100)
    mode: str = _f("pingpong", "what happens at the end", choices=("pingpong", "loop", "stop"))


@dataclass(frozen=True, kw_only=True)
class ObstacleConfig:
    shape: str = _f("circle", "obstacle shape", choices=("circle", "box"))
    center: tuple[float, float] = _f((0.0, 0.0), "[m] centre (x, y) at t=0", length=2)
    radius: float = _f(0.5, "[m] circle radius", gt=0)
    size: tuple[float, float] = _f(
        (1.0, 1.0), "[m] box full extents (x, y) in its frame", length=2, gt=0
    )
    yaw: float = _f(0.0, "[rad] box rotation about z")
    path: PathConfig | None = _f(
        None,
        "makes the obstacle move: waypoints relative to nothing, "
        "absolute (x, y); the first waypoint replaces centre",
    )
    name: str = _f("", "optional label")


@dataclass(frozen=True, kw_only=True)
class TargetConfig:
    position: tuple[float, float] = _f((0.0, 0.0), "[m] target (x, y) at t=0", length=2)
    path: PathConfig | None = _f(None, "makes the target move")


@dataclass(frozen=True, kw_only=True)
class WorldConfig:
    bounds: tuple[float, float, float, float] = _f(
        (-1.0, 9.0, -1.0, 9.0), "[m] arena (xmin, xmax, ymin, ymax); its edge is a wall", length=4
    )
    start: tuple[float, float, float] = _f((0.0, 0.0, 0.0), "[m, m, rad] start pose", length=3)
    target: TargetConfig = _nested(TargetConfig, "the target")
    obstacles: tuple[ObstacleConfig, ...] = _f((), "circles and boxes, static or moving")
    field_resolution: float = _f(
        0.05,
        "[m] node spacing of the static world's signed distance field (mjnav/maps/field.py), "
        "which planners, tracker and checks query for the static obstacles and walls",
        gt=0,
        le=0.5,
    )


@dataclass(frozen=True, kw_only=True)
class RobotConfig:
    radius: float = _f(0.25, "[m] footprint radius used for collisions and inflation", gt=0)
    half_track: float = _f(0.2, "[m] b of eqs. 50-51 (Table 1)", gt=0)
    wheel_speed_max: float = _f(
        1.0, "[m/s] limit on each wheel's rim speed |v_r|, |v_l|", ge=0.01, le=20
    )
    v_max: float = _f(0.8, "[m/s] limit on the body linear speed", ge=0.01, le=20)
    omega_max: float = _f(2.0, "[rad/s] limit on the body angular speed", ge=0.01, le=50)
    safety_margin: float = _f(
        0.05,
        "[m] planners and tracker keep the footprint this far from every surface where they "
        "can; steps closer count as clearance_violations",
        ge=0,
    )


@dataclass(frozen=True, kw_only=True)
class DisturbanceConfig:
    """Disturbance injected into the plant (paper section 5.2-5.3).

    ``d1``: Gaussian, mean 0, variance 0.03; ``d2``: mean 0.1, variance 0.03; both added to the
    applied body velocities [v, omega] every control step (our reading, see method notes).
    ``custom`` takes ``mean`` and ``variance`` as given.
    """

    model: str = _f("none", "disturbance model", choices=choices("disturbance"))
    mean: tuple[float, float] = _f(
        (0.0, 0.0),
        "[m/s, rad/s] custom mean on (v, omega), or [m, m] on (x, y) with enters=state",
        length=2,
    )
    variance: tuple[float, float] = _f(
        (0.0, 0.0), "[(m/s)^2, (rad/s)^2] custom variance", length=2, ge=0
    )
    enters: str = _f(
        "velocity",
        "where it is added: the applied body velocity, or the state (scaled by the control period)",
        choices=("velocity", "state"),
    )


@dataclass(frozen=True, kw_only=True)
class MujocoConfig:
    """The MuJoCo vehicle (models/diffbot): its firmware wheel loop and the video options.

    Physics runs at the model's 2 ms timestep; the firmware's wheel-speed PI loop runs every
    ``wheel_loop_period`` (50 Hz) on encoder-measured wheel speeds; ``loop.control_period`` must
    be a whole number of wheel-loop periods.
    """

    wheel_loop_period: float = _f(
        0.02, "[s] period of the vehicle's wheel-speed PI loop", ge=0.001, le=1.0
    )
    kp: float = _f(
        0.5, "[N m s/rad] wheel PI proportional gain (torque per wheel-speed error)", ge=0
    )
    ki: float = _f(5.0, "[N m/rad] wheel PI integral gain", ge=0)
    integral_band: float = _f(
        0.02, "[m/s] the PI integrates only while the rim-speed error is within this band", gt=0
    )
    video_camera: str = _f(
        "top", "video camera: the arena from above or behind the robot", choices=("top", "chase")
    )
    video_width: int = _f(640, "[px] video frame width", ge=16, le=4096)
    video_height: int = _f(480, "[px] video frame height", ge=16, le=4096)
    video_fps: float = _f(30.0, "[1/s] video frames per simulated second", gt=0, le=240)


@dataclass(frozen=True, kw_only=True)
class SerialConfig:
    """The vehicle over a 50 Hz serial link (docs/protocol.md, mjnav/plants/serial.py)."""

    port: str = _f(
        "",
        "device path or pyserial URL (loop://, socket://host:port); empty: start the emulator "
        "(mjnav vehicle-sim) on a pty and stop it afterwards",
    )
    stale_after: float = _f(
        0.1, "[s] no telemetry for this long: the link is stale (event, zero command)", gt=0
    )
    timeout: float = _f(
        0.5, "[s] no telemetry for this long: link fault, reconnect with back-off", gt=0
    )
    fec: int = _f(
        24,
        "[bytes] Reed-Solomon parity per frame, corrects half as many damaged bytes (0: plain "
        "COBS + CRC-16 frames); the vehicle must use the same (docs/protocol.md)",
        ge=0,
        le=64,
        multiple_of=2,
    )
    frame_log: str = _f(
        "", "file that gets every frame sent and accepted, as JSON lines (empty: none)"
    )
    emulator_corrupt: float = _f(
        0.0,
        "[-] fault injection in the emulator the host starts (port empty): probability that a "
        "byte is replaced, both directions",
        ge=0,
        lt=1,
    )


@dataclass(frozen=True, kw_only=True)
class PlantConfig:
    kind: str = _f("mujoco", "which plant", choices=choices("plant"))
    mujoco: MujocoConfig = _nested(
        MujocoConfig, "the MuJoCo vehicle (plant.kind = mujoco, and the serial emulator)"
    )
    serial: SerialConfig = _nested(SerialConfig, "the serial link (plant.kind = serial)")


@dataclass(frozen=True, kw_only=True)
class LidarConfig:
    """The planar LIDAR cast with ``mj_multiRay`` from the diffbot's ``lidar`` site."""

    beams: int = _f(360, "[-] beams per scan, evenly spread over the field of view", ge=1, le=4096)
    fov: float = _f(
        2 * math.pi, "[rad] field of view, centred on the heading", gt=0, le=2 * math.pi
    )
    max_range: float = _f(10.0, "[m] farther surfaces give no return", gt=0)
    min_range: float = _f(0.05, "[m] nearer surfaces give no return", ge=0)
    noise: float = _f(0.01, "[m] std of the Gaussian range noise (0: exact ranges)", ge=0)
    dropout: float = _f(0.01, "[-] probability that a beam gives no return", ge=0, lt=1)
    rate: float = _f(10.0, "[1/s] scans per second (a scan is held between updates)", gt=0, le=1000)


@dataclass(frozen=True, kw_only=True)
class LocalizationConfig:
    """The AMCL-style particle filter (mjnav/sensing/particle_filter.py) and scan obstacles."""

    resolution: float = _f(0.05, "[m] cell size of the static occupancy grid", gt=0, le=0.5)
    particles_min: int = _f(200, "[-] fewest particles KLD sampling may keep", ge=10, le=100000)
    particles_max: int = _f(2000, "[-] most particles KLD sampling may keep", ge=10, le=100000)
    kld_err: float = _f(0.02, "[-] KLD sampling bound epsilon", gt=0, lt=1)
    kld_z: float = _f(2.33, "[-] upper standard normal quantile of KLD sampling (0.99)", gt=0)
    kld_bin: tuple[float, float] = _f(
        (0.2, 0.2), "[m, rad] KLD histogram bin size (x and y, heading)", length=2, gt=0
    )
    alpha: tuple[float, float, float, float] = _f(
        (0.05, 0.05, 0.05, 0.05),
        "[-] odometry noise alpha1..4: rot from rot, rot from trans, trans from trans, "
        "trans from rot (Thrun et al., Probabilistic Robotics, table 5.6)",
        length=4,
        ge=0,
    )
    beams: int = _f(
        60, "[-] beams of the scan the filter weighs (evenly subsampled)", ge=1, le=4096
    )
    z_hit: float = _f(0.95, "[-] weight of the Gaussian hit term (likelihood field)", ge=0, le=1)
    z_rand: float = _f(0.05, "[-] weight of the uniform random term", ge=0, le=1)
    sigma_hit: float = _f(0.05, "[m] std of the hit term", gt=0)
    resample_ess: float = _f(
        0.5, "[-] resample when the effective sample size falls below this fraction", gt=0, le=1
    )
    alpha_slow: float = _f(0.01, "[-] smoothing of the slow average beam likelihood", gt=0, le=1)
    alpha_fast: float = _f(0.3, "[-] smoothing of the fast average beam likelihood", gt=0, le=1)
    lost_likelihood: float = _f(
        0.8, "[1/m] 'lost' below this fast average of the per-beam likelihood", ge=0
    )
    lost_ratio: float = _f(
        0.5, "[-] 'lost' also while the fast average is below this fraction of the slow", ge=0
    )
    initial_xy: float = _f(0.3, "[m] the initial pose is known to +- this (x and y)", ge=0)
    initial_theta: float = _f(0.2, "[rad] the initial heading is known to +- this", ge=0)
    lost_timeout: float = _f(
        10.0, "[s] lost this long without recovering: the run stops (LocalizationLost)", gt=0
    )
    scan_timeout: float = _f(
        1.0,
        "[s] no new LIDAR scan for this long (a dead sensor, scans lost on the link): the run "
        "stops (LocalizationLost) instead of driving on odometry alone",
        gt=0,
    )
    obstacle_gap: float = _f(
        0.15, "[m] scan points farther than this from the map are obstacle points", gt=0
    )
    cluster_gap: float = _f(0.25, "[m] neighbouring obstacle points closer than this join", gt=0)
    min_points: int = _f(3, "[-] smallest cluster taken as an obstacle", ge=1)
    track_velocities: bool = _f(
        False,
        "estimate detected obstacles' velocities (track slopes over 1 s) and hand them to the "
        "planners; false: velocities unknown (measured better on paper-dynamic, see M5 notes)",
    )
    detect_margin: float = _f(
        0.0, "[m] added to a detected circle's radius (fit error, pose error, latency)", ge=0
    )
    beacon_noise: tuple[float, float] = _f(
        (0.02, 0.01), "[m, rad] std of the target beacon's range and bearing", length=2, ge=0
    )


@dataclass(frozen=True, kw_only=True)
class SensingConfig:
    kind: str = _f(
        "truth", "where the measurement y (eq. 53) comes from", choices=choices("sensing")
    )
    max_range: float = _f(10.0, "[m] obstacles farther than this are not seen; d_o saturates", gt=0)
    noise_distance: float = _f(0.0, "[m] std of noise on d_g and d_o", ge=0)
    noise_bearing: float = _f(0.0, "[rad] std of noise on theta_g and theta_o", ge=0)
    lidar: LidarConfig = _nested(LidarConfig, "the LIDAR (sensing.kind = lidar)")
    localization: LocalizationConfig = _nested(
        LocalizationConfig, "particle filter and scan obstacles (sensing.kind = lidar)"
    )
    map: str = _f(
        "known",
        "sensing.kind = lidar: the static map given in advance (a particle filter localises on "
        "it), or built online from the scans (mjnav/maps/online.py; the pose from wheel "
        "odometry, unknown cells free)",
        choices=("known", "online"),
    )


@dataclass(frozen=True, kw_only=True)
class AStarConfig:
    resolution: float = _f(0.05, "[m] occupancy grid cell size", gt=0, le=1.0)
    clearance: float = _f(0.15, "[m] extra inflation beyond the robot radius", ge=0)
    cruise_speed: float = _f(0.5, "[m/s] speed used to time the path", ge=0.01, le=20)
    smooth: bool = _f(True, "shortcut the grid path by line-of-sight")
    sweep_moving: float = _f(
        2.0,
        "[s] moving obstacles are blocked along their current "
        "velocity for this long (0: plan on the snapshot)",
        ge=0,
    )


# The RFNN knobs where mjnav reads the paper otherwise than it prints (M11), by `readings`:
# "paper" is each as printed (eq. 7's product, eq. 53's nearest obstacle, eq. 11's bound on the
# command box, eq. 42's random starts at one speed, eq. 5's strict shortest, every step with
# `updates_per_step` EKF updates: None) and, for the clearance row the paper does not print,
# mjnav's reading before M11 (recovering toward any obstacle); "mjnav" the readings of the
# two-layer navigator (method notes; mjnav/planning/rfnn/planner.py says why each).
READINGS: dict[str, dict[str, Any]] = {
    "paper": {
        "firing": "product",
        "obstacle_input": "nearest",
        "first_updates": None,
        "output_headroom": 1.0,
        "start_speeds": (1.0,),
        "warm_start": False,
        "length_tolerance": 0.0,
        "clearance_recovery": "any",
    },
    "mjnav": {
        "firing": "normalised",
        "obstacle_input": "threat",
        "first_updates": 10,
        "output_headroom": 2.0,
        "start_speeds": (1.0, 0.75),
        "warm_start": True,
        "length_tolerance": 0.02,
        "clearance_recovery": "ahead",
    },
}


@dataclass(frozen=True, kw_only=True)
class RFNNConfig:
    """The RFNN planner (eqs. 4-19, 34-42). Defaults are Table 1's where the paper gives one."""

    centers: tuple[tuple[float, float, float, float], tuple[float, float, float, float]] = _f(
        ((0.0, 0.0, -math.pi / 2, -math.pi / 2), (10.0, 5.0, math.pi / 2, math.pi / 2)),
        "Table 1 c: two rows of membership centres, columns in `column_order`",
    )
    sigma: tuple[float, float, float, float] = _f(
        (2.5, 1.0, 1.0, 1.0), "Table 1 sigma: membership widths, columns in `column_order`", gt=0
    )
    column_order: str = _f(
        "dg_do_thg_tho",
        "how Table 1's columns map to the inputs: [d_g, d_o, theta_g, theta_o] (ours, see "
        "method notes) or the order of eq. 53 [d_g, theta_g, d_o, theta_o]",
        choices=("dg_do_thg_tho", "eq53"),
    )
    gamma: float = _f(0.3, "recurrent self-feedback weight of eq. 8 (Table 1)", ge=0, lt=1)
    firing: str | None = _f(
        None,
        "eq. 7's rule firing: normalised to sum to one (ours: TSK's weighted average; Table 1's "
        "d_o memberships are both ~0 between their centres, which stalled plans 2-3 m from an "
        "obstacle), or the product as printed. Unset: as `readings` says",
        choices=("normalised", "product"),
    )
    consequent: str = _f(
        "sum_abs",
        "the factor of eq. 9: the paper's sum of the inputs, the sum of their magnitudes (ours:"
        " never cancels), or 1",
        choices=("sum", "sum_abs", "constant"),
    )
    eta: tuple[float, float] = _f((0.3, 0.3), "output bound of eq. 11 per output (Table 1)", gt=0)
    output_headroom: float | None = _f(
        None,
        "eq. 11's bound 1/eta is mapped onto this multiple of the plan's command box (the "
        "command is clipped to the box). At 1 the reference speed sits at 86% of the bound, "
        "where eq. 11's slope is 1/49 of its slope at 0: the EKF lags it (0.55 of 0.6 m/s). "
        "Unset: as `readings` says",
        ge=1,
    )
    starts: int = _f(8, "random initial weight sets tried per plan (eq. 42)", ge=1, le=64)
    start_speeds: tuple[float, ...] | None = _f(
        None,
        "each start's reference speed as a fraction of `speed`, repeated over the starts (eq. "
        "42's starts differ in it; see mjnav/planning/rfnn/planner.py). Unset: as `readings` "
        "says",
        gt=0,
        le=1,
    )
    length_tolerance: float | None = _f(
        None,
        "[-] plans no longer than the shortest by this fraction count as equally short (eq. 5), "
        "and the quickest of them is taken. Unset: as `readings` says",
        ge=0,
    )
    warm_start: bool | None = _f(
        None,
        "start 0 begins from the weights the previous plan had trained by the time the new one "
        "starts (a prior the EKF refines), not from random ones. Unset: as `readings` says",
    )
    init_scale: float = _f(0.1, "std of the random initial weights", gt=0)
    p0: float = _f(1000.0, "initial EKF covariance P = p0 I", gt=0)
    q_ekf: float = _f(10.0, "EKF process noise Q = q_ekf I (eq. 15), keeps P from collapsing", ge=0)
    speed: float = _f(0.6, "[m/s] reference speed of the progress observation", ge=0.01, le=20)
    turn_rate: float = _f(
        1.5, "[rad/s] reference turn rate of the heading observations", ge=0.01, le=50
    )
    threat_distance: float = _f(
        1.2,
        "[m] an obstacle surface closer than this, ahead, brings in the obstacle constraint",
        gt=0,
    )
    safe_clearance: float = _f(
        0.2, "[m] wanted gap between the footprint and an obstacle surface", ge=0
    )
    terminal_radius: float = _f(0.2, "[m] a plan ends this close to the target", gt=0)
    max_steps: int = _f(600, "longest plan [steps]", ge=1, le=20000)
    time_budget: float = _f(0.5, "[s] t of eq. 17: a plan taking longer is a failure", gt=0)
    predict_moving: float = _f(
        3.0,
        "[s] moving obstacles are extrapolated along their velocity this long in the rollout "
        "(0: plan on the snapshot)",
        ge=0,
    )
    sweep_lead: float = _f(
        1.0,
        "[s] in the rollout a moving obstacle occupies the capsule it sweeps until this "
        "long after the rollout's time (see planning/rfnn/geometry.py)",
        ge=0,
    )
    sweep: bool = _f(
        False,
        "with predict_moving > 0: keep clear of the capsule a moving obstacle sweeps "
        "(true) or only of its extrapolated position (false)",
    )
    backend: str = _f(
        "numba",
        "the compiled rollout, or the NumPy reference it is tested on",
        choices=("numba", "numpy"),
    )
    updates_per_step: int = _f(
        3, "EKF updates of the weights before each rollout step is taken", ge=1, le=10
    )
    obstacle_input: str | None = _f(
        None,
        "the network's d_o, theta_o (eq. 53's obstacle inputs): 'threat' those of the obstacle "
        "the plan avoids at that step (the first on the straight way to the goal within reach, "
        "moving ones along their predicted motion), the nearest one's when none threatens; "
        "'nearest' the nearest obstacle's always, as eq. 53 prints it. The sensed y and the "
        "Delta of eq. 18 use the nearest in both. Unset: as `readings` says",
        choices=("threat", "nearest"),
    )
    first_updates: int | None = _f(
        None,
        "EKF updates before a plan's first step: the initial weights (eq. 42's random ones, or "
        "the warm start) trained to the plan's context before its first command, so that a "
        "plan does not start slow (the first step of a plan in the open: 0.33 of 0.6 m/s with "
        "3, 0.55 with 10, 0.59 with 20; 20 lets doorway's plans graze the margin). Unset: as "
        "`readings` says (paper: `updates_per_step`, as every other step)",
        ge=1,
        le=100,
    )
    clearance_recovery: str | None = _f(
        None,
        "the clearance row's desired d_o (planning/rfnn/planner.py, row 2) recovers at the "
        "reference speed toward an obstacle ahead only, held beside one ('ahead', M11), or "
        "toward any ('any', before M11; the paper prints no such row). Unset: as `readings` says",
        choices=("ahead", "any"),
    )
    route: str = _f(
        "grid",
        "the global layer (mjnav/planning/route.py): 'grid' plans a route on the inflated "
        "static field and the RFNN plans toward a sub-goal on it; 'none' is the paper's single "
        "layer, the RFNN toward the target",
        choices=("grid", "none"),
    )
    readings: str = _f(
        "auto",
        "how the knobs left unset read the paper where mjnav departs from its print "
        "(`READINGS`): 'mjnav' (normalised firing, the threatening obstacle, 10 first "
        "updates, headroom 2, starts at 1 and 0.75 of the speed, the warm start, eq. 5's 2% "
        "tie, clearance recovered toward an obstacle ahead), 'paper' (each as printed: the "
        "product firing, the nearest obstacle, ...; the clearance row as before M11); "
        "'auto': 'mjnav' with route = 'grid', 'paper' with route = 'none' (the paper's single "
        "layer is the paper's planner). Resolved when the config is made",
        choices=("auto", "mjnav", "paper"),
    )
    lookahead: float = _f(
        3.0,
        "[m] with route = grid: the sub-goal is the farthest route point in line of sight "
        "within this path length",
        gt=0,
    )
    renew_distance: float = _f(
        1.0, "[m] with route = grid: a plan toward a sub-goal is renewed this far before it", ge=0
    )

    def __post_init__(self) -> None:
        """Resolve ``readings`` and the knobs it sets (`READINGS`): an unset knob takes the
        reading's value, a set one is kept, so the config (and every run record) names the
        values a run used."""
        readings = self.readings
        if readings == "auto":
            readings = "paper" if self.route == "none" else "mjnav"
        object.__setattr__(self, "readings", readings)
        values = dict(READINGS[readings])
        if values["first_updates"] is None:
            values["first_updates"] = self.updates_per_step
        for name, value in values.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)


@dataclass(frozen=True, kw_only=True)
class OptiConfig:
    """OPTI baseline: one NLP over the whole path (CasADi Opti + ipopt); mjnav/planning/opti.py."""

    steps_scale: float = _f(
        1.0, "[-] N = ceil(steps_scale x the A* warm start's step count) (fixed final time)", gt=0
    )
    margin: float = _f(0.05, "[m] clearance kept beyond the robot radius", ge=0)
    terminal_tolerance: float = _f(0.05, "[m] |p_N - target| bound", gt=0)
    smooth_weight: float = _f(0.1, "[s^2] weight on command differences |u_{k+1} - u_k|^2", ge=0)
    forward_only: bool = _f(True, "v >= 0 (false: down to -v_max)")
    predict_moving: bool = _f(
        True, "extrapolate moving obstacles at their sensed velocity over the plan"
    )
    max_iter: int = _f(3000, "[-] ipopt iteration limit", ge=1, le=100000)
    tolerance: float = _f(1e-6, "[-] ipopt tol", gt=0)
    max_cpu_time: float = _f(0.0, "[s] ipopt time limit (0: none)", ge=0)
    violation_tol: float = _f(
        1e-4, "[m, m/s, rad/s] a solution violating a constraint by more is a failure", gt=0
    )


@dataclass(frozen=True, kw_only=True)
class PlannerConfig:
    kind: str = _f("rfnn", "which planner", choices=choices("planner"))
    dt: float = _f(0.2, "[s] time step of a plan", ge=0.01, le=2.0)
    astar: AStarConfig = _nested(AStarConfig, "A* options")
    rfnn: RFNNConfig = _nested(RFNNConfig, "RFNN options")
    opti: OptiConfig = _nested(OptiConfig, "OPTI (numerical optimisation baseline) options")


@dataclass(frozen=True, kw_only=True)
class PIDConfig:
    """Heading and distance loops in the manner of the paper's ref. [35]."""

    kp_dist: float = _f(1.5, "[1/s] along-track distance gain", ge=0)
    ki_dist: float = _f(0.3, "[1/s^2] along-track integral gain", ge=0)
    kd_dist: float = _f(0.0, "[-] along-track derivative gain", ge=0)
    kp_heading: float = _f(4.0, "[1/s] heading gain", ge=0)
    ki_heading: float = _f(0.0, "[1/s^2] heading integral gain", ge=0)
    kd_heading: float = _f(0.1, "[-] heading derivative gain", ge=0)
    lookahead: float = _f(0.4, "[s] the heading loop aims at the plan this far ahead", ge=0)
    integral_limit: float = _f(0.5, "anti-windup clamp on each integrator state", gt=0)


@dataclass(frozen=True, kw_only=True)
class NMPCConfig:
    """Tube NMPC of eqs. 20-25 (section 3.2.1); the conventions are in mjnav/control/nmpc.py."""

    horizon: int = _f(20, "[steps] N, the prediction horizon", ge=1, le=200)
    dt: float = _f(0.0, "[s] NMPC step; 0: the control period", ge=0, le=1.0)
    solver: str = _f(
        "auto",
        "NLP solver; auto (= sqp): SQP with the exact Hessian, its QPs by a Riccati interior "
        "point in numba (mjnav/control/nmpc/sqp.py); a step it does not finish is solved "
        "again from the same guess by fatrop (ipopt without it), and its status says so; "
        "fatrop, ipopt: CasADi's interior points (fatrop: the default before M14)",
        choices=("auto", "fatrop", "ipopt", "sqp"),
    )
    sqp_max_iter: int = _f(
        8, "[-] solver = sqp: SQP iterations before the step is handed over", ge=1, le=1000
    )
    codegen: bool = _f(
        True,
        "solver = sqp: compile its QP-data function with the system C compiler, once (cached "
        "under $MJNAV_CACHE or ~/.cache/mjnav); interpreted by CasADi without a compiler",
    )
    q_position: float = _f(
        25.0, "[1/m^2] Q on the position error (eq. 22; 25:15:1, sec. 5.2)", gt=0
    )
    r_linear: float = _f(15.0, "[s^2/m^2] R on the linear-velocity deviation (eq. 22)", gt=0)
    r_angular: float = _f(1.0, "[s^2/rad^2] R on the angular-velocity deviation (eq. 22)", gt=0)
    q_heading: float = _f(
        1.0, "[1/rad^2] Q on the heading error, as 2(1 - cos e) (ours: the paper gives none)", ge=0
    )
    terminal_scale: float = _f(
        1.5,
        "[-] c in (d/alpha) Q_f = c P, P the LQ cost-to-go; eq. 25 holds on the tube for "
        "c >= 1.28 with the default weights (ours)",
        ge=1,
    )
    design_speed: float = _f(
        0.5, "[m/s] reference speed at which the terminal cost of eq. 25 is designed", gt=0
    )
    tube_radius: float = _f(
        0.1, "[m] the tube level d of eq. 24 is J_min of a lateral offset this large", gt=0
    )
    accel_max: float = _f(1.5, "[m/s^2] bound on |dv/dt| between NMPC steps", gt=0)
    alpha_max: float = _f(6.0, "[rad/s^2] bound on |domega/dt| between NMPC steps", gt=0)
    allow_reverse: bool = _f(True, "allow v < 0 (down to -v_max)")
    obstacles: int = _f(
        3,
        "[-] nearest obstacles taken as circle constraints (0: none): with static = field the "
        "moving and scan-detected ones, else every obstacle",
        ge=0,
        le=64,
    )
    obstacle_margin: float = _f(
        0.02, "[m] clearance always kept beyond the robot radius (the hard floor)", ge=0
    )
    obstacle_rows: str = _f(
        "all",
        "which obstacle slots a solve states: 'all' (every slot, unused ones far away), or "
        "'within_reach': obstacles that cannot reach the robot within the horizon are left out "
        "and a step with none near solves a problem without obstacle rows (0.75 ms less per "
        "solve in mjnav bench here; the same optimum to 4e-5, but another interior-point path: "
        "on paper-static with LIDAR it collided in 3 of 100 seeds against 1 of 100 with 'all')",
        choices=("all", "within_reach"),
    )
    static: str = _f(
        "field",
        "the static world (every circle, box and wall): a half-plane per stage from the "
        "distance field at the shifted previous solution, robot.safety_margin kept where it can "
        "be (soft) and obstacle_margin always (hard); or circles: the static obstacles among "
        "the nearest circle constraints (no walls; boxes as `boxes` says)",
        choices=("field", "circles"),
    )
    margin_weight: float = _f(
        1.0e4,
        "[1/m^2] price of each metre the footprint gives up of robot.safety_margin (squared)",
        ge=0,
    )
    predict_obstacles: bool = _f(
        True, "extrapolate moving obstacles along their velocity over the horizon"
    )
    obstacle_speed_uncertainty: float = _f(
        0.5,
        "[-] the soft keep-out of a moving obstacle grows by this fraction of its speed times "
        "the prediction's age (at most 0.2 m over the horizon), on top of robot.safety_margin",
        ge=0,
        le=10,
    )
    boxes: str = _f(
        "bounding_circle",
        "box obstacles among the circle constraints: their bounding circle, or skip: the "
        "tracker then keeps no distance from them at all (only the plan's clearance does)",
        choices=("skip", "bounding_circle"),
    )
    max_iter: int = _f(50, "[-] solver iteration limit per step", ge=1, le=10000)
    tolerance: float = _f(1e-5, "[-] solver convergence tolerance (fatrop and ipopt ``tol``)", gt=0)
    max_cpu_time: float = _f(
        0.0, "[s] ipopt's time limit per step (0: none; fatrop has none, max_iter caps it)", ge=0
    )
    violation_tol: float = _f(
        1e-5, "[m, rad, m/s] a solution is applied only if no constraint is violated by more", gt=0
    )
    max_failures: int = _f(
        3, "[steps] consecutive failures before a safe stop and a replan request", ge=1
    )
    length_tolerance: float = _f(
        0.02,
        "[-] plans no longer than the shortest by this fraction count as equally short (eq. 5), "
        "and the quickest of them is taken",
        ge=0,
    )
    warm_start: bool = _f(True, "start each solve from the shifted previous solution")


@dataclass(frozen=True, kw_only=True)
class LearningConfig:
    """PD-type iterative learning of the disturbance (eqs. 26-33); see mjnav/control/ilc.py."""

    enabled: bool = _f(True, "learn the disturbance and add the estimate to the NMPC model")
    window: int = _f(10, "[steps] k, the length of the moving window (Fig. 4)", ge=2, le=1000)
    lambda_f: float = _f(1.0, "[-] forgetting factor of eq. 30 (Table 1: 0.9)", ge=0, le=1)
    lambda_p: float = _f(0.002, "[-] proportional gain of eq. 30 (Table 1: 0.1)", ge=0)
    lambda_d: float = _f(0.15, "[-] derivative gain of eq. 30 (Table 1: 3)", ge=0)
    space: str = _f(
        "velocity",
        "the estimate: body velocity [m/s, rad/s] added to u, or a world-frame state rate "
        "[m/s, m/s, rad/s] added to the state derivative",
        choices=("velocity", "state"),
    )
    error: str = _f(
        "prediction",
        "e of eq. 31: sigma predicted by the model with the estimate minus sigma measured, or "
        "sigma_d = 0 (e = x - z, the paper's literal reading)",
        choices=("prediction", "tracking"),
    )
    gain_units: str = _f(
        "step",
        "eq. 30's gains act on sigma per NMPC step (dimensionless) or per second ([1/s])",
        choices=("step", "second"),
    )
    estimate_limit: float = _f(
        1.0, "[m/s, rad/s] an estimate larger than this is dropped (reset, logged)", gt=0
    )
    grow: bool = _f(
        True, "learn from the first step on a window growing to k (false: wait for k steps)"
    )


@dataclass(frozen=True, kw_only=True)
class TrackerConfig:
    kind: str = _f("nmpc", "which tracker", choices=choices("tracker"))
    pid: PIDConfig = _nested(PIDConfig, "PID options")
    nmpc: NMPCConfig = _nested(NMPCConfig, "tube NMPC options")
    learning: LearningConfig = _nested(LearningConfig, "iterative learning options")


@dataclass(frozen=True, kw_only=True)
class LoopConfig:
    control_period: float = _f(0.1, "[s] period of the control loop", ge=0.001, le=1.0)
    beta: float = _f(0.5, "[m] brake radius around the target (Table 1)", gt=0)
    delta_bound: float = _f(0.5, "Delta_bound of eq. 19 (Table 1)", gt=0)
    q_delta_far: tuple[float, float, float, float] = _f(
        (0.2, 0.0, 0.0, 0.0),
        "Q_Delta diagonal on (d_g, theta_g, d_o, theta_o) away from target and obstacles (eq. 18)",
        length=4,
        ge=0,
    )
    q_delta_near: tuple[float, float, float, float] = _f(
        (0.2, 0.0, 4.0, 0.0),
        "Q_Delta diagonal when an obstacle or the target is near",
        length=4,
        ge=0,
    )
    near_distance: float = _f(1.5, "[m] 'near' for switching Q_Delta", gt=0)
    check_ahead: float = _f(
        3.0,
        "[s] replan when the next seconds of the plan, checked against "
        "the current scene, come closer than the robot radius to an obstacle"
        " (ours, beside eq. 19; 0 disables)",
        ge=0,
    )
    check_predicted: bool = _f(
        True,
        "the check_ahead test moves each moving obstacle along its sensed velocity (false: "
        "where it is now, so a plan that passes behind it is blocked)",
    )
    brake_on_entry: bool = _f(
        False,
        "brake as soon as the robot is within beta, instead of "
        "when the current plan ends within beta (Algorithm 1)",
    )
    max_plan_failures: int = _f(
        20, "consecutive failed plans before the run gives up", ge=1, le=100000
    )
    fallback: str = _f(
        "astar",
        "what plans when the configured planner (rfnn, opti) fails: 'astar', or 'none' so that a "
        "run measures the planner alone (its failures end the run as plan_failed)",
        choices=("astar", "none"),
    )
    fallback_renew: float = _f(
        1.0,
        "[s] a plan the fallback made when the configured planner failed is renewed this long "
        "after it starts, so that the configured planner plans again and the fallback carries "
        "the robot no farther than it must (0: the fallback's plan is kept until it ends or "
        "Delta, a blocked plan or the tracker asks for a new one)",
        ge=0,
    )


@dataclass(frozen=True, kw_only=True)
class Config:
    scenario: ScenarioMeta = _nested(ScenarioMeta, "name, description, time limit")
    world: WorldConfig = _nested(WorldConfig, "arena, start, target, obstacles")
    robot: RobotConfig = _nested(RobotConfig, "vehicle geometry and limits")
    disturbance: DisturbanceConfig = _nested(DisturbanceConfig, "injected disturbance")
    plant: PlantConfig = _nested(PlantConfig, "the plant")
    sensing: SensingConfig = _nested(SensingConfig, "the measurement source")
    planner: PlannerConfig = _nested(PlannerConfig, "the planner")
    tracker: TrackerConfig = _nested(TrackerConfig, "the tracker")
    loop: LoopConfig = _nested(LoopConfig, "the navigation loop")
