"""Loading a scenario into a `Config`: TOML files and built-in scenarios, ``--set``
overrides, type and range validation, cross-field checks of the world.

`load_config` rejects unknown keys, wrong types and out-of-range values with a `ConfigError`
that names the file, the key path, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from importlib import resources
from pathlib import Path
from typing import Any

from mjnav.config.schema import Config
from mjnav.errors import ConfigError, UserError
from mjnav.world import World

# --------------------------------------------------------------------------- validation


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return "a table"
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if origin is tuple:
        return "an array"
    return str(tp)


def _check_number(v: Any, src: str, key: str, meta: dict[str, Any], integer: bool) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or (integer and isinstance(v, float)):
        raise ConfigError(src, key, v, "expected an integer" if integer else "expected a number")
    if isinstance(v, int) and abs(v) > 2**63:  # float(v) would overflow, no count is this big
        raise ConfigError(src, key, v, "expected a number of at most 2**63 in magnitude")
    if not math.isfinite(v):
        raise ConfigError(src, key, v, "expected a finite number")
    checks = (
        ("gt", "> {}", v > meta.get("gt", -math.inf)),
        ("ge", ">= {}", v >= meta.get("ge", -math.inf)),
        ("lt", "< {}", v < meta.get("lt", math.inf)),
        ("le", "<= {}", v <= meta.get("le", math.inf)),
    )
    if not all(ok for _, _, ok in checks):
        bounds = [text.format(meta[rule]) for rule, text, _ in checks if rule in meta]
        raise ConfigError(src, key, v, "allowed: " + " and ".join(bounds))
    if "multiple_of" in meta and v % meta["multiple_of"]:
        raise ConfigError(src, key, v, f"allowed: a multiple of {meta['multiple_of']}")
    return int(v) if integer else float(v)


def _convert(tp: Any, v: Any, src: str, key: str, meta: dict[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if v is None:
            return None
        return _convert(args[0], v, src, key, meta)
    if dataclasses.is_dataclass(tp):
        if not isinstance(v, dict):
            raise ConfigError(src, key, v, "expected a table")
        return _build(tp, v, src, key)
    if tp is bool:
        if not isinstance(v, bool):
            raise ConfigError(src, key, v, "expected true or false")
        return v
    if tp is int or tp is float:
        return _check_number(v, src, key, meta, integer=tp is int)
    if tp is str:
        if not isinstance(v, str):
            raise ConfigError(src, key, v, "expected a string")
        choices = meta.get("choices")
        if choices and v not in choices:
            raise ConfigError(src, key, v, "allowed: " + ", ".join(choices))
        return v
    if origin is tuple:
        if not isinstance(v, list | tuple):
            raise ConfigError(src, key, v, "expected an array")
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            inner_meta = {} if dataclasses.is_dataclass(args[0]) else meta
            return tuple(
                _convert(args[0], x, src, f"{key}[{i}]", inner_meta) for i, x in enumerate(v)
            )
        if len(v) != len(args):
            raise ConfigError(src, key, v, f"expected an array of {len(args)} numbers")
        return tuple(
            _convert(a, x, src, f"{key}[{i}]", meta)
            for i, (a, x) in enumerate(zip(args, v, strict=True))
        )
    raise TypeError(f"unsupported config type {tp!r}")  # a bug in mjnav, not a user error


def _build(cls: type, raw: dict[str, Any], src: str, prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in raw:
        if k not in fields:
            key = f"{prefix}.{k}" if prefix else k
            raise ConfigError(src, key, raw[k], "unknown key; allowed keys: " + ", ".join(fields))
    kwargs = {}
    for name, f in fields.items():
        if name in raw:
            key = f"{prefix}.{name}" if prefix else name
            kwargs[name] = _convert(hints[name], raw[name], src, key, dict(f.metadata))
    return cls(**kwargs)


# --------------------------------------------------------------------------- loading


def builtin_scenarios() -> dict[str, str]:
    """Names of the built-in scenarios mapped to their one-line descriptions."""
    out = {}
    for entry in sorted(resources.files("mjnav.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name[:-5]] = data.get("scenario", {}).get("description", "")
    return out


def _is_path(scenario: str) -> bool:
    return scenario.endswith(".toml") or "/" in scenario


def scenario_source(scenario: str) -> str:
    """How messages name a scenario: its file path, or ``<built-in NAME>``."""
    return str(Path(scenario)) if _is_path(scenario) else f"<built-in {scenario}>"


def _read_source(scenario: str) -> tuple[str, dict[str, Any]]:
    if _is_path(scenario):
        path = Path(scenario)
        if path.is_dir():
            raise UserError(
                f"{scenario}: is a directory; a scenario is a built-in name or a .toml file"
            )
        if not path.is_file():
            raise UserError(f"{scenario}: no such scenario file")
        src = str(path)
        try:
            text = path.read_bytes().decode("utf-8")
        except UnicodeDecodeError as exc:
            raise UserError(
                f"{src}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset "
                f"{exc.start}); a scenario file is TOML, in UTF-8"
            ) from None
        except OSError as exc:
            raise UserError(f"{src}: cannot read: {exc.strerror}") from None
    else:
        names = builtin_scenarios()
        if scenario not in names:
            raise UserError(
                f"{scenario}: no such built-in scenario; built-in: {', '.join(names)} "
                "(or give a path to a .toml file)"
            )
        src = f"<built-in {scenario}>"
        text = resources.files("mjnav.scenarios").joinpath(f"{scenario}.toml").read_text()
    try:
        return src, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{src}: malformed TOML: {exc}") from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"tracker.pid.kp_heading=3"`` -> (["tracker", "pid", "kp_heading"], 3)."""
    if "=" not in text:
        raise UserError(f"--set {text!r}: expected key.path=value")
    key, value = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise UserError(f"--set {text!r}: empty part in the key path")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()  # a bare word is a string: --set planner.kind=astar
    return parts, parsed


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    for text in overrides:
        parts, value = parse_override(text)
        node = raw
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise UserError(f"--set {text!r}: {p} is not a table")
            node = child
        node[parts[-1]] = value
    return raw


def config_from_dict(raw: dict[str, Any], source: str = "<dict>") -> Config:
    cfg = _build(Config, raw, source, "")
    validate_world(cfg, source)
    return cfg


REQUIRED = (("world", "start"), ("world", "target"))  # every other table is optional


def _check_required(raw: dict[str, Any], src: str) -> None:
    """The world's start and target must be given (a default target at the origin would be a
    run that "succeeds" at once wherever the start is)."""
    for path in REQUIRED:
        node: Any = raw
        for i, part in enumerate(path):
            if not isinstance(node, dict) or part not in node:
                key = ".".join(path[: i + 1])
                raise UserError(
                    f"{src}: {key}: missing; a scenario must give world.start = [x, y, theta] "
                    "and world.target (position = [x, y], or a path); every other key is optional"
                )
            node = node[part]


def load_config(scenario: str, overrides: list[str] | None = None) -> Config:
    """Load a built-in scenario by name or a TOML file by path, apply ``--set`` overrides."""
    src, raw = _read_source(scenario)
    raw = apply_overrides(raw, overrides or [])
    meta = raw.setdefault("scenario", {})
    if isinstance(meta, dict) and "name" not in meta:  # else _build says "expected a table"
        meta["name"] = Path(scenario).stem
    cfg = _build(Config, raw, src, "")  # every given key's type and range first
    _check_required(raw, src)
    validate_world(cfg, src)
    return cfg


def validate_world(cfg: Config, source: str) -> None:
    """Cross-field checks: bounds ordered, start and target free, paths well formed."""
    w = cfg.world
    xmin, xmax, ymin, ymax = w.bounds
    if not (xmin < xmax and ymin < ymax):
        raise ConfigError(source, "world.bounds", list(w.bounds), "need xmin < xmax, ymin < ymax")
    paths = [(f"world.obstacles[{i}].path", ob.path) for i, ob in enumerate(w.obstacles)]
    for key, path in [*paths, ("world.target.path", w.target.path)]:
        if path is not None and len(path.waypoints) < 1:
            raise ConfigError(source, f"{key}.waypoints", [], "need at least one waypoint")
    _check_sizes(cfg, source)
    world = World(cfg.world)
    r = cfg.robot.radius
    sx, sy, _ = w.start
    tx, ty = (float(v) for v in world.target_position(0.0))
    for label, key, (px, py) in (
        ("start", "world.start", (sx, sy)),
        ("target", "world.target.position", (tx, ty)),
    ):
        if not (xmin < px < xmax and ymin < py < ymax):
            value = list(w.start) if label == "start" else [px, py]
            raise ConfigError(
                source, key, value, f"the {label} must lie inside world.bounds {list(w.bounds)}"
            )
        clearance, idx = world.clearance((px, py), 0.0)
        if label == "start" and clearance < r:
            what = f"obstacle world.obstacles[{idx}]" if idx >= 0 else "the arena wall"
            raise ConfigError(
                source,
                key,
                list(w.start),
                f"the start is inside {what} (clearance {clearance:.4g} m < robot radius {r} m)",
            )
        if label == "target" and clearance < 0:
            what = f"obstacle world.obstacles[{idx}]" if idx >= 0 else "the arena wall"
            raise ConfigError(source, key, [px, py], f"the target is inside {what}")


MAX_CELLS = 2001 * 2001  # nodes of any one grid: a 100 m square at 5 cm, ~100 MB of field
MAX_STEPS = 1_000_000  # control steps of one run (scenario.time_limit / loop.control_period)


def _check_sizes(cfg: Config, source: str) -> None:
    """Values that size an allocation or a render: the arena in grid cells, the obstacles
    against the arena, the run's control steps."""
    w = cfg.world
    xmin, xmax, ymin, ymax = w.bounds
    width, height = xmax - xmin, ymax - ymin
    grids = (
        ("world.field_resolution", w.field_resolution),
        ("planner.astar.resolution", cfg.planner.astar.resolution),
        ("sensing.localization.resolution", cfg.sensing.localization.resolution),
    )
    for key, res in grids:
        cells = (width / res + 1.0) * (height / res + 1.0)  # float: a huge arena is inf
        if not cells <= MAX_CELLS:
            raise ConfigError(
                source,
                "world.bounds",
                list(w.bounds),
                f"the arena is {width:.4g} m x {height:.4g} m, {cells:.3g} cells at {key} = "
                f"{res} m; allowed: at most {MAX_CELLS} cells per grid (a 100 m square at 0.05 m)",
            )
    diag = math.hypot(width, height)
    for i, ob in enumerate(w.obstacles):
        sizes = [("radius", ob.radius)] if ob.shape == "circle" else [("size", max(ob.size))]
        for name, v in sizes:
            if v > diag:
                raise ConfigError(
                    source,
                    f"world.obstacles[{i}].{name}",
                    ob.radius if name == "radius" else list(ob.size),
                    f"allowed: at most the arena's diagonal ({diag:.4g} m)",
                )
        points = [("center", ob.center)]
        if ob.path is not None:
            points += [(f"path.waypoints[{k}]", p) for k, p in enumerate(ob.path.waypoints)]
        for name, (px, py) in points:
            if not (xmin - diag <= px <= xmax + diag and ymin - diag <= py <= ymax + diag):
                raise ConfigError(
                    source,
                    f"world.obstacles[{i}].{name}",
                    [px, py],
                    f"allowed: within the arena's diagonal ({diag:.4g} m) of world.bounds",
                )
    steps = cfg.scenario.time_limit / cfg.loop.control_period
    if steps > MAX_STEPS:
        raise ConfigError(
            source,
            "scenario.time_limit",
            cfg.scenario.time_limit,
            f"{steps:.3g} control steps of loop.control_period = {cfg.loop.control_period} s; "
            f"allowed: at most {MAX_STEPS} steps per run",
        )


def config_to_dict(cfg: Any) -> Any:
    """A plain-data copy (tuples as lists) of a config, for JSON run records."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: config_to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [config_to_dict(x) for x in cfg]
    return cfg
