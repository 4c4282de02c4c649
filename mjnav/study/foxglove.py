"""Runs in Foxglove: the run record's steps and events as Foxglove messages, into an MCAP file
(``mjnav run --mcap``, ``mjnav export RUN_DIR --mcap``) or live over Foxglove's WebSocket
server (``mjnav run --live``), with the Foxglove SDK (``pip install mjnav[mcap]``).

Both ways read the same thing, the dictionaries `mjnav.record.RunRecord` writes (a step
record, an event), so a run written as it goes and a run exported afterwards (a killed run's
too, up to its last finished step) carry the same topics. Timestamps are the simulated time.

Topics (Foxglove's own schemas, frame ``map`` = the world's frame, z up):

=====================  ====================  ==================================================
topic                  schema                what
=====================  ====================  ==================================================
/world                 SceneUpdate           walls, boxes, cylinders, a fixed target (first step)
/world/moving          SceneUpdate           the moving obstacles (and a moving target) where
                                             they are (every step)
/robot/pose            PoseInFrame           the true pose (every step)
/robot/estimate        PoseInFrame           the sensed pose (every step)
/tf                    FrameTransform        map -> base_link at the true pose (every step)
/plan                  SceneUpdate           the planned path (each plan)
/nmpc/horizon          SceneUpdate           the NMPC's predicted positions (each solved step)
/lidar/scan            LaserScan             the thinned scan, from the sensor (each scan)
/pf/particles          PosesInFrame          the thinned particles (each scan)
/metrics               JSON                  y (eq. 53), Delta, J_min, the tube level, the
                                             disturbance estimate, timings (every step)
/events                Log                   every event, its fields as text
/map                   Grid                  ``sensing.map = "online"``: the occupancy map in
                                             percent (50: unseen), when it changed, at most
                                             once a second
=====================  ====================  ==================================================
"""

from __future__ import annotations

import base64
import json
import math
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.config import Config
from mjnav.errors import UserError
from mjnav.world import World

FRAME = "map"
ROBOT_FRAME = "base_link"
HEIGHT = 0.3  # [m] drawn height of obstacles and walls
WALL = 0.05  # [m] drawn thickness of the arena's walls
TOPICS = (
    "/world",
    "/world/moving",
    "/robot/pose",
    "/robot/estimate",
    "/tf",
    "/plan",
    "/nmpc/horizon",
    "/lidar/scan",
    "/pf/particles",
    "/metrics",
    "/events",
)
MAP_TOPIC = "/map"  # only with sensing.map = "online"
METRICS = {  # /metrics field: the step record's key
    "d_g": ("y", 0),
    "theta_g": ("y", 1),
    "d_o": ("y", 2),
    "theta_o": ("y", 3),
    "delta": ("delta", None),
    "J_min": ("tracker_J_min", None),
    "tube_level": ("tracker_tube_level", None),
    "solve_ms": ("tracker_solve_ms", None),
    "control_ms": ("control_ms", None),
    "v_cmd": ("command", 0),
    "omega_cmd": ("command", 1),
}


class FoxgloveUnavailable(UserError):
    """The Foxglove SDK is not installed (an optional extra)."""


def sdk():
    try:
        import foxglove
    except ImportError as exc:  # an optional extra
        raise FoxgloveUnavailable(
            "--mcap / --live / export --mcap: needs the Foxglove SDK: pip install 'mjnav[mcap]'"
        ) from exc
    return foxglove


def _ns(t: float) -> int:
    return round(float(t) * 1e9)


class FoxgloveLog:
    """Turns step records and events into messages on one `foxglove.Context` (its sinks: an
    MCAP writer, a server). ``step`` and ``event`` take the record's dictionaries."""

    def __init__(self, cfg: Config, context: Any = None, speed: float = 0.0) -> None:
        """``speed`` > 0 paces the messages to that many times the simulated time (1: real
        time, for a viewer watching live); 0: as fast as they come."""
        fg = sdk()
        self.speed = float(speed)
        self._wall0: float | None = None
        from foxglove import channels as ch

        self.m = fg.messages
        self.cfg, self.world = cfg, World(cfg.world)
        kw = {"context": context} if context is not None else {}
        self.ch = {
            "/world": ch.SceneUpdateChannel("/world", **kw),
            "/world/moving": ch.SceneUpdateChannel("/world/moving", **kw),
            "/robot/pose": ch.PoseInFrameChannel("/robot/pose", **kw),
            "/robot/estimate": ch.PoseInFrameChannel("/robot/estimate", **kw),
            "/tf": ch.FrameTransformChannel("/tf", **kw),
            "/plan": ch.SceneUpdateChannel("/plan", **kw),
            "/nmpc/horizon": ch.SceneUpdateChannel("/nmpc/horizon", **kw),
            "/lidar/scan": ch.LaserScanChannel("/lidar/scan", **kw),
            "/pf/particles": ch.PosesInFrameChannel("/pf/particles", **kw),
            "/metrics": fg.Channel(
                "/metrics",
                schema={
                    "type": "object",
                    "properties": {
                        **{k: {"type": "number"} for k in METRICS},
                        "disturbance": {"type": "array", "items": {"type": "number"}},
                        "rung": {"type": "string"},
                    },
                },
                message_encoding="json",
                **kw,
            ),
            "/events": ch.LogChannel("/events", **kw),
        }
        if cfg.sensing.kind == "lidar" and cfg.sensing.map == "online":
            self.ch[MAP_TOPIC] = ch.GridChannel(MAP_TOPIC, **kw)
        self._world_sent = False
        self._last_plan: list | None = None

    # ------------------------------------------------------------------ messages
    def _ts(self, t: float):
        sec = math.floor(t)
        return self.m.Timestamp(sec=int(sec), nsec=round((t - sec) * 1e9) % 1_000_000_000)

    def _pose(self, x: float, y: float, yaw: float, z: float = 0.0):
        m = self.m
        return m.Pose(
            position=m.Vector3(x=float(x), y=float(y), z=float(z)),
            orientation=m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
        )

    def _color(self, r: float, g: float, b: float, a: float = 1.0):
        return self.m.Color(r=r, g=g, b=b, a=a)

    def _name(self, i: int) -> str:
        """The entity id of obstacle ``i``: its name in the scenario, or its index."""
        return self.cfg.world.obstacles[i].name or f"obstacle_{i}"

    def _shape_entity(self, t: float, eid: str, sh, color) -> Any:
        m = self.m
        if sh.kind == "circle":
            d = 2 * sh.radius
            cyl = m.CylinderPrimitive(
                pose=self._pose(sh.cx, sh.cy, 0.0, HEIGHT / 2),
                size=m.Vector3(x=d, y=d, z=HEIGHT),
                bottom_scale=1.0,
                top_scale=1.0,
                color=color,
            )
            return m.SceneEntity(timestamp=self._ts(t), frame_id=FRAME, id=eid, cylinders=[cyl])
        cube = m.CubePrimitive(
            pose=self._pose(sh.cx, sh.cy, sh.yaw, HEIGHT / 2),
            size=m.Vector3(x=2 * sh.hx, y=2 * sh.hy, z=HEIGHT),
            color=color,
        )
        return m.SceneEntity(timestamp=self._ts(t), frame_id=FRAME, id=eid, cubes=[cube])

    def _world(self, t: float) -> None:
        m = self.m
        grey, target_c = self._color(0.55, 0.55, 0.6), self._color(0.1, 0.8, 0.2)
        ents = []
        moving = set(self.world.moving_indices)
        for i, sh in enumerate(self.world.obstacles_at(t)):
            if i not in moving:
                ents.append(self._shape_entity(t, self._name(i), sh, grey))
        xmin, xmax, ymin, ymax = self.world.bounds
        walls = []
        for cx, cy, sx, sy in (
            ((xmin + xmax) / 2, ymin, xmax - xmin, WALL),
            ((xmin + xmax) / 2, ymax, xmax - xmin, WALL),
            (xmin, (ymin + ymax) / 2, WALL, ymax - ymin),
            (xmax, (ymin + ymax) / 2, WALL, ymax - ymin),
        ):
            walls.append(
                m.CubePrimitive(
                    pose=self._pose(cx, cy, 0.0, HEIGHT / 2),
                    size=m.Vector3(x=sx, y=sy, z=HEIGHT),
                    color=grey,
                )
            )
        ents.append(m.SceneEntity(timestamp=self._ts(t), frame_id=FRAME, id="walls", cubes=walls))
        if self.cfg.world.target.path is None:  # a moving target is on /world/moving
            ents.append(self._target(t, target_c))
        self.ch["/world"].log(m.SceneUpdate(entities=ents), log_time=_ns(t))

    def _target(self, t: float, color) -> Any:
        m = self.m
        tx, ty = self.world.target_position(t)
        return m.SceneEntity(
            timestamp=self._ts(t),
            frame_id=FRAME,
            id="target",
            spheres=[
                m.SpherePrimitive(
                    pose=self._pose(tx, ty, 0.0, 0.1),
                    size=m.Vector3(x=0.2, y=0.2, z=0.2),
                    color=color,
                )
            ],
        )

    def _line(self, t: float, eid: str, pts: np.ndarray, color, width: float) -> Any:
        m = self.m
        line = m.LinePrimitive(
            type=m.LinePrimitiveLineType.LineStrip,
            pose=self._pose(0.0, 0.0, 0.0),
            thickness=width,
            scale_invariant=False,
            points=[m.Point3(x=float(x), y=float(y), z=0.02) for x, y in pts],
            color=color,
        )
        ent = m.SceneEntity(timestamp=self._ts(t), frame_id=FRAME, id=eid, lines=[line])
        return m.SceneUpdate(entities=[ent])

    # ------------------------------------------------------------------ the record's dicts
    def new_run(self) -> None:
        """The next run on the same channels (live: one server for every seed)."""
        self._world_sent, self._last_plan, self._wall0 = False, None, None

    def close(self) -> None:
        """Nothing to close: the channels' sinks (an MCAP file, a server) belong to others."""

    def _pace(self, t: float) -> None:
        if self.speed <= 0:
            return
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0 = now - t / self.speed
        ahead = self._wall0 + t / self.speed - now
        if ahead > 0:
            time.sleep(ahead)

    def step(self, rec: dict[str, Any]) -> None:
        m, t = self.m, float(rec["t"])
        ns = _ns(t)
        self._pace(t)
        if not self._world_sent:
            self._world(t)
            self._world_sent = True
        orange = self._color(1.0, 0.55, 0.1)
        movers = [
            self._shape_entity(t, self._name(i), sh, orange)
            for i, sh in zip(
                self.world.moving_indices, self.world.moving_obstacles_at(t), strict=True
            )
        ]
        if self.cfg.world.target.path is not None:
            movers.append(self._target(t, self._color(0.1, 0.8, 0.2)))
        self.ch["/world/moving"].log(m.SceneUpdate(entities=movers), log_time=ns)
        x, y, th = (float(v) for v in rec["pose"])
        self.ch["/robot/pose"].log(
            m.PoseInFrame(timestamp=self._ts(t), frame_id=FRAME, pose=self._pose(x, y, th)),
            log_time=ns,
        )
        ex, ey, eth = (float(v) for v in rec["estimate"])
        self.ch["/robot/estimate"].log(
            m.PoseInFrame(timestamp=self._ts(t), frame_id=FRAME, pose=self._pose(ex, ey, eth)),
            log_time=ns,
        )
        self.ch["/tf"].log(
            m.FrameTransform(
                timestamp=self._ts(t),
                parent_frame_id=FRAME,
                child_frame_id=ROBOT_FRAME,
                translation=m.Vector3(x=x, y=y, z=0.0),
                rotation=m.Quaternion(x=0.0, y=0.0, z=math.sin(th / 2), w=math.cos(th / 2)),
            ),
            log_time=ns,
        )
        if self._last_plan is not None:  # the plan in force at this step
            path, self._last_plan = self._last_plan, None
            self.ch["/plan"].log(
                self._line(t, "plan", np.asarray(path), self._color(0.2, 0.4, 1.0), 0.03),
                log_time=ns,
            )
        hor = rec.get("tracker_horizon")
        if hor is not None:
            self.ch["/nmpc/horizon"].log(
                self._line(t, "horizon", np.asarray(hor), self._color(1.0, 0.1, 0.6), 0.05),
                log_time=ns,
            )
        scan = rec.get("sensing_scan")
        if scan is not None:
            sx, sy, sth = scan["sensor"]
            inf = float("inf")
            ranges = [inf if r is None else float(r) for r in scan["ranges"]]
            self.ch["/lidar/scan"].log(
                m.LaserScan(
                    timestamp=self._ts(float(scan["t"])),
                    frame_id=FRAME,
                    pose=self._pose(sx, sy, sth, 0.1),
                    start_angle=float(scan["start_angle"]),
                    end_angle=float(scan["end_angle"]),
                    ranges=ranges,
                    intensities=[],
                ),
                log_time=ns,
            )
        parts = rec.get("sensing_particle_poses")
        if parts is not None:
            self.ch["/pf/particles"].log(
                m.PosesInFrame(
                    timestamp=self._ts(t),
                    frame_id=FRAME,
                    poses=[self._pose(px, py, pth) for px, py, pth in np.asarray(parts)],
                ),
                log_time=ns,
            )
        grid = rec.get("sensing_map")
        if grid is not None and MAP_TOPIC in self.ch:
            cols = grid["shape"][1]
            self.ch[MAP_TOPIC].log(
                m.Grid(
                    timestamp=self._ts(float(grid["t"])),
                    frame_id=FRAME,
                    pose=self._pose(grid["x0"], grid["y0"], 0.0),
                    column_count=int(cols),
                    cell_size=m.Vector2(x=grid["resolution"], y=grid["resolution"]),
                    row_stride=int(cols),
                    cell_stride=1,
                    fields=[
                        m.PackedElementField(
                            name="occupancy", offset=0, type=m.PackedElementFieldNumericType.Uint8
                        )
                    ],
                    data=zlib.decompress(base64.b64decode(grid["occupancy_zlib_b64"])),
                ),
                log_time=ns,
            )
        out: dict[str, Any] = {}
        for name, (key, i) in METRICS.items():
            v = rec.get(key)
            if v is not None and i is not None:
                v = v[i]
            if v is not None and math.isfinite(float(v)):
                out[name] = float(v)
        est = rec.get("tracker_estimate")
        if est is not None:
            out["disturbance"] = [float(v) for v in est]
        if rec.get("tracker_rung") is not None:
            out["rung"] = str(rec["tracker_rung"])
        self.ch["/metrics"].log(out, log_time=ns)

    def event(self, rec: dict[str, Any]) -> None:
        m, t = self.m, float(rec["t"])
        kind = str(rec.get("event", "event"))
        if kind == "plan" and rec.get("path") is not None:
            self._last_plan = rec["path"]  # drawn with the next step (a plan's first step)
        fields = {k: v for k, v in rec.items() if k not in ("t", "event", "path")}
        bad = kind in ("collision", "timeout", "gave_up", "localization_lost")
        level = m.LogLevel.Warning if bad else m.LogLevel.Info
        text = kind + (" " + json.dumps(fields, default=str) if fields else "")
        self.ch["/events"].log(
            m.Log(timestamp=self._ts(t), level=level, message=text, name="mjnav"),
            log_time=_ns(t),
        )


class McapSink:
    """A `FoxgloveLog` into its own MCAP file (one per run): ``step``/``event``/``close``."""

    def __init__(self, cfg: Config, path: Path) -> None:
        fg = sdk()
        self.context = fg.Context()
        self.writer = fg.open_mcap(str(path), allow_overwrite=True, context=self.context)
        self.log = FoxgloveLog(cfg, self.context)
        self.path = path

    def step(self, rec: dict[str, Any]) -> None:
        self.log.step(rec)

    def event(self, rec: dict[str, Any]) -> None:
        self.log.event(rec)

    def close(self) -> None:
        self.writer.close()


def start_live(cfg: Config, port: int, speed: float) -> tuple[Any, FoxgloveLog]:
    """(server, log): Foxglove's WebSocket server on 127.0.0.1:``port`` and a `FoxgloveLog`
    on its context, paced at ``speed`` x real time (0: as fast as the run goes)."""
    fg = sdk()
    server = fg.start_server(name="mjnav", host="127.0.0.1", port=port)
    return server, FoxgloveLog(cfg, None, speed)


def export_mcap(run_dir: Path) -> list[Path]:
    """``mjnav export RUN_DIR --mcap``: ``run.mcap`` beside each seed's record under
    ``run_dir`` (a seed directory or a run's directory of them), from its config, steps and
    events (a killed run's up to its last finished step). Returns the files written."""
    from mjnav.config.load import config_from_dict
    from mjnav.record import read_jsonl

    run_dir = Path(run_dir)
    seeds = [run_dir] if (run_dir / "steps.jsonl").exists() else sorted(
        p for p in run_dir.glob("seed-*") if (p / "steps.jsonl").exists()
    )  # fmt: skip
    out = []
    for d in seeds:
        raw = json.loads((d / "config.json").read_text())
        cfg = config_from_dict(raw, str(d / "config.json"))
        steps = read_jsonl(d / "steps.jsonl")
        events = read_jsonl(d / "events.jsonl") if (d / "events.jsonl").exists() else []
        sink = McapSink(cfg, d / "run.mcap")
        try:
            replay(sink, steps, events)
        finally:
            sink.close()
        out.append(d / "run.mcap")
    return out


def replay(sink: Any, steps: list[dict], events: list[dict]) -> None:
    """Feed steps and events in the order the run wrote them: the events of a time before the
    step of that time (the loop logs a plan, then the step it starts)."""
    i = 0
    for rec in steps:
        while i < len(events) and float(events[i]["t"]) <= float(rec["t"]) - 1e-9:
            sink.event(events[i])
            i += 1
        sink.step(rec)
    for ev in events[i:]:
        sink.event(ev)
