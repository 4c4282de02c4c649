"""BARN worlds (Perille et al., "Benchmarking Metric Ground Navigation", SSRR 2020) as scenarios.

BARN publishes each world as a Gazebo world file (``jackal_helper/worlds/BARN/world_N.world``:
``unit_cylinder`` models of radius 0.075 m on a grid of 0.15 m cells) and the optimal path
through it as grid cells (``path_files/path_N.npy``). `import_barn` converts a checkout of
them to mjnav scenario files in BARN's own frame (start (-2, 3) facing +y, goal (-2, 13), as
its ``run.py``), and `index` is the table of per-world figures the ``barn`` experiment reads:
cylinder count and BARN's optimal path length (the path's cells to metres as BARN's
``path_coord_to_gazebo_coord``, with the start and the goal added, as its ``report_test.py``).

BARN's worlds are MIT-licensed, Copyright (c) 2022 Zifan Xu; the files written say so.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from mjnav.errors import UserError

START = (-2.0, 3.0, 1.5707963)  # BARN's run.py: INIT_POSITION
GOAL = (-2.0, 13.0)  # INIT_POSITION + GOAL_POSITION (0, 10)
BOUNDS = (-6.0, 2.0, 1.0, 15.0)  # [m] the arena mjnav drives in (the side walls are cylinders)
TIME_LIMIT = 100.0  # [s] BARN's
RADIUS = 0.075  # [m] BARN's cylinder radius
TOP_SPEED = 2.0  # [m/s] the Jackal's, in BARN's optimal time
ATTRIBUTION = "Perille et al. 2020; BARN worlds MIT licence, Copyright (c) 2022 Zifan Xu"
_WORLD = re.compile(r"world_(\d+)\.world$")


def cell_to_world(cells: np.ndarray) -> np.ndarray:
    """[m] (n, 2) BARN path cells (row, column) to its world frame (``path_coord_to_gazebo_coord``
    of BARN's run.py)."""
    cells = np.asarray(cells, dtype=float).reshape(-1, 2)
    r_shift = -RADIUS - 30 * RADIUS * 2
    c_shift = RADIUS + 5
    return np.column_stack([cells[:, 0] * 2 * RADIUS + r_shift, cells[:, 1] * 2 * RADIUS + c_shift])


def optimal_length(cells: np.ndarray) -> float:
    """[m] BARN's optimal path length: its path's cells in metres, the start and goal added."""
    pts = np.vstack([START[:2], cell_to_world(cells), GOAL])
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())


def score(success: bool, time_s: float, optimal_m: float) -> float:
    """BARN's score of one run: ``success * OT / clip(AT, 2 OT, 8 OT)``, OT = optimal / 2 m/s."""
    ot = optimal_m / TOP_SPEED
    return float(success) * ot / float(np.clip(time_s, 2 * ot, 8 * ot))


def read_world(path: Path) -> list[tuple[float, float, float]]:
    """(x, y, radius) of every cylinder model in a Gazebo world file; the pose saved in the
    world's ``<state>`` wins over the model's own, as Gazebo loads it."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise UserError(f"{path}: not a readable Gazebo world file ({exc})") from None
    world = root.find("world")
    if world is None:
        raise UserError(f"{path}: no <world> element")
    state = {
        m.get("name"): m.findtext("pose")
        for m in world.findall("state/model")
        if m.findtext("pose") is not None
    }
    out = []
    for model in world.findall("model"):
        name = model.get("name") or ""
        if "cylinder" not in name:
            continue
        pose = state.get(name) or model.findtext("pose")
        if pose is None:
            raise UserError(f"{path}: model {name!r} has no <pose>")
        try:
            x, y = (float(v) for v in pose.split()[:2])
        except ValueError:
            raise UserError(f"{path}: model {name!r}: pose {pose!r} is not numbers") from None
        radius = model.findtext(".//cylinder/radius")
        out.append((x, y, float(radius) if radius else RADIUS))
    if not out:
        raise UserError(f"{path}: no cylinder models (BARN's are named unit_cylinder_*)")
    return out


def scenario_text(index: int, cylinders: list[tuple[float, float, float]], optimal: float) -> str:
    """The scenario TOML of one BARN world, in the layout of mjnav's BARN files."""
    lines = [
        f"# BARN world {index} ({ATTRIBUTION}): {len(cylinders)} cylinders r = {RADIUS} m.",
        f"# Start and goal as in BARN's run.py; BARN's optimal path length for this world: "
        f"{optimal:.3f} m.",
        "[scenario]",
        f'name = "barn-{index:03d}"',
        f'description = "BARN world {index}, {len(cylinders)} cylinders"',
        f"time_limit = {TIME_LIMIT}",
        "",
        "[world]",
        f"bounds = [{', '.join(str(b) for b in BOUNDS)}]",
        f"start = [{', '.join(str(s) for s in START)}]",
        f"target = {{ position = [{GOAL[0]}, {GOAL[1]}] }}",
        "obstacles = [",
        *(
            f'  {{ shape = "circle", radius = {r:g}, center = [{x:.4f}, {y:.4f}] }},'
            for x, y, r in cylinders
        ),
        "]",
        "",
    ]
    return "\n".join(lines)


def import_barn(checkout: Path, out: Path) -> list[Path]:
    """Convert every ``world_N.world`` (and ``path_files/path_N.npy``) under a BARN checkout
    to ``out/barn-NNN.toml`` with an ``index.json``; returns the files written."""
    checkout = Path(checkout)
    if not checkout.exists():
        raise UserError(f"{checkout}: no such directory")
    found = sorted(
        (int(m.group(1)), p)
        for p in checkout.rglob("world_*.world")
        if (m := _WORLD.search(p.name)) is not None
    )
    if not found:
        raise UserError(
            f"{checkout}: no BARN world files (jackal_helper/worlds/BARN/world_N.world) under it"
        )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table, written = {}, []
    for n, world in found:
        cylinders = read_world(world)
        path_file = world.parent / "path_files" / f"path_{n}.npy"
        if not path_file.exists():
            raise UserError(f"{path_file}: BARN's path file of world {n} is missing")
        optimal = optimal_length(np.load(path_file))
        target = out / f"barn-{n:03d}.toml"
        target.write_text(scenario_text(n, cylinders, optimal))
        table[str(n)] = {
            "file": target.name,
            "cylinders": len(cylinders),
            "optimal_length_m": round(optimal, 4),
        }
        written.append(target)
    (out / "index.json").write_text(json.dumps(table, indent=1) + "\n")
    return written


def find_index(world: Path) -> dict[str, dict]:
    """The ``index.json`` beside a world file or in its parent directory ({} if none)."""
    for d in (world.parent, world.parent.parent):
        f = d / "index.json"
        if f.exists():
            try:
                return json.loads(f.read_text())
            except json.JSONDecodeError as exc:
                raise UserError(f"{f}: not valid JSON ({exc})") from None
    return {}


def world_number(path: Path) -> int:
    """BARN's index of a world from its file name (``barn-NNN.toml``)."""
    m = re.search(r"barn-(\d+)\.toml$", Path(path).name)
    if m is None:
        raise UserError(f"{path}: not a BARN world file name (barn-NNN.toml)")
    return int(m.group(1))


def optimal_of(path: Path, index: dict[str, dict]) -> float:
    """[m] a world's optimal path length: its index entry, else the file's header line."""
    n = world_number(path)
    if str(n) in index:
        return float(index[str(n)]["optimal_length_m"])
    m = re.search(r"optimal path length for this world: ([\d.]+) m", Path(path).read_text())
    if m is None:
        raise UserError(f"{path}: no optimal path length (no index.json beside it, none in it)")
    return float(m.group(1))
