"""``mjnav experiment barn``: the BARN benchmark's worlds, one run per world and row.

Each row is a navigator: ``rfnn-route`` (the default: the paper's RFNN toward sub-goals on a
global route, tube NMPC), ``rfnn-single`` (the paper's single layer, ``route = "none"``: its
RFNN reads the paper as printed, ``planner.rfnn.readings``), ``rfnn-local`` (mjnav's RFNN
without the route: the single layer with mjnav's readings, which tells the route's part from
theirs) and ``astar-pid`` (the baseline). Every row runs every world through the sweep engine
(`mjnav.study.sweep`: a process pool, or Ray with ``engine = "ray"``; resumable: a finished
run is not run again), one seed (the sweep's seed 0 of ``--seed``) and disturbance d1 unless
``--set`` says otherwise.

Per world: outcome, time, path length, clearance, safety-margin violations, who planned
(``plans_by``: a success the A* fallback carried says so), and BARN's score
``success * OT / clip(AT, 2 OT, 8 OT)``, OT = optimal length / 2 m/s (the Jackal's top speed),
AT the time the robot first came within the loop's goal radius (``loop.beta``) of the goal
(`arrival_time`: BARN's run.py stops its clock at its goal radius).
Its ceiling is 0.5; mjnav's robot plans at 0.6 m/s, so a run that drives BARN's optimal path
without a stop scores 0.6 / 2 = 0.3 (`score_ceiling`; the straight 10 m scores 0.36).
Writes ``barn.json`` (every run), ``barn.md`` (one line per row) and ``barn.png`` (success and
score against the world's index, which orders BARN's worlds by difficulty).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.errors import UserError
from mjnav.record import write_json
from mjnav.scenarios.barn import TOP_SPEED, find_index, optimal_of, score, world_number

ROWS: dict[str, tuple[str, ...]] = {
    "rfnn-route": ('planner.kind="rfnn"', 'tracker.kind="nmpc"', 'planner.rfnn.route="grid"'),
    "rfnn-single": ('planner.kind="rfnn"', 'tracker.kind="nmpc"', 'planner.rfnn.route="none"'),
    "rfnn-local": (
        'planner.kind="rfnn"',
        'tracker.kind="nmpc"',
        'planner.rfnn.route="none"',
        'planner.rfnn.readings="mjnav"',
    ),
    "astar-pid": ('planner.kind="astar"', 'tracker.kind="pid"'),
}
DEFAULT_ROWS = ("rfnn-route",)
DEFAULT_WORLDS = Path("../shared/barn/worlds")


def world_files(specs: Sequence[str | Path]) -> list[Path]:
    """The BARN world files a ``--worlds`` list names: directories (every ``barn-*.toml`` in
    them) and files, sorted by world index."""
    files: list[Path] = []
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            found = sorted(p.glob("barn-*.toml"))
            if not found:
                raise UserError(f"--worlds {p}: no barn-NNN.toml files in it")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise UserError(f"--worlds {p}: no such file or directory")
    unique = {f.resolve(): f for f in files}
    return sorted(unique.values(), key=world_number)


def score_ceiling(optimal_m: float, path_m: float, speed: float) -> float:
    """BARN's score of a run that drives ``path_m`` at ``speed`` without a stop: what mjnav's
    robot could at best score on a world."""
    return score(True, path_m / speed, optimal_m)


def run_barn(
    worlds: Sequence[Path],
    out: Path,
    *,
    rows: Sequence[str] = DEFAULT_ROWS,
    plant: str = "kinematic",
    overrides: Sequence[str] = (),
    seed: int = 0,
    engine: str = "local",
    workers: int | None = None,
    plot: bool = True,
    on_run: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run every row on every world; returns (and writes) the result."""
    from mjnav.study.sweep import Sweep, run_sweep

    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        raise UserError(f"--rows {','.join(unknown)}: allowed: {', '.join(ROWS)}")
    index = find_index(worlds[0]) if worlds else {}
    optimal = {str(w): optimal_of(w, index) for w in worlds}
    out = Path(out)
    result: dict[str, Any] = {
        "plant": plant,
        "overrides": list(overrides),
        "seed": seed,
        "worlds": [world_number(w) for w in worlds],
        "rows": {},
    }
    for row in rows:
        sweep = Sweep(
            name=f"barn-{row}",
            scenarios=tuple(str(w) for w in worlds),
            axes={a: (None,) for a in ("planners", "trackers", "plants", "disturbances")},
            seeds=1,
            root_seed=seed,
            overrides=('disturbance.model="d1"', f'plant.kind="{plant}"', *ROWS[row], *overrides),
            engine=engine,
            base=out / row,
        )
        tic = time.perf_counter()
        summary = run_sweep(sweep, out / row, workers=workers, on_run=on_run)
        wall = time.perf_counter() - tic
        runs = []
        for w, run, r in zip(worlds, summary["runs"], sweep.runs(), strict=True):
            at = success_time(run, out / row / r.key)
            s = score(run["success"], at if at is not None else run["sim_time_s"], optimal[str(w)])
            runs.append({"world": world_number(w), "optimal_length_m": optimal[str(w)],
                         "arrival_time_s": at, "score": s, **run})  # fmt: skip
        result["rows"][row] = {"summary": row_summary(runs), "wall_time_s": wall, "runs": runs}
    write_json(out / "barn.json", result)
    (out / "barn.md").write_text(markdown(result))
    if plot and result["rows"]:
        figure(result, out / "barn.png")
    return result


def success_time(run: dict[str, Any], run_dir: Path) -> float | None:
    """[s] AT of a successful run (None for a failed one): `arrival_time`, or the run's end
    when the robot came within the goal radius only while braking after its last recorded
    step (BARN's clock would stop there or later, so the score is not flattered)."""
    if not run["success"]:
        return None
    at = arrival_time(run_dir)
    return float(run["sim_time_s"]) if at is None else at


def arrival_time(run_dir: Path) -> float | None:
    """[s] AT of BARN's score: when the robot's true position first came within the loop's goal
    radius (``loop.beta``) of the target, as BARN's run.py stops its clock at its goal radius
    (the run goes on to brake there); None if it never did."""
    cfg = json.loads((run_dir / "config.json").read_text())
    target = np.asarray(cfg["world"]["target"]["position"], dtype=float)
    beta = float(cfg["loop"]["beta"])
    with open(run_dir / "steps.jsonl") as f:
        for line in f:
            step = json.loads(line)
            if np.hypot(*(np.asarray(step["pose"][:2]) - target)) <= beta:
                return float(step["t"])
    return None


def row_summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """A row's figures over its worlds."""
    n = len(runs)
    plans = sum(int(r["plans"]) for r in runs)
    fallback = sum(int(r["fallback_plans"]) for r in runs)
    outcomes: dict[str, int] = {}
    for r in runs:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    ok = [r for r in runs if r["success"]]
    return {
        "worlds": n,
        "success": sum(bool(r["success"]) for r in runs) / n,
        "collisions": sum(bool(r["collided"]) for r in runs) / n,
        "outcomes": outcomes,
        "score_mean": float(np.mean([r["score"] for r in runs])),
        "plans": plans,
        "fallback_plans": fallback,
        "fallback_share": fallback / plans if plans else 0.0,
        "worlds_with_fallback": sum(int(r["fallback_plans"]) > 0 for r in runs),
        "time_s_mean_success": float(np.mean([r["arrival_time_s"] for r in ok])) if ok else None,
        "min_clearance_m": float(min(r["min_clearance_m"] for r in runs)),
        "clearance_violations": int(sum(int(r["clearance_violations"]) for r in runs)),
    }


def markdown(result: dict[str, Any]) -> str:
    head = (
        "| row | worlds | success | collisions | outcomes | mean score | plans by a fallback "
        "| worlds with a fallback plan | mean AT of a success [s] | min clearance [m] "
        "| margin violations [steps] |"
    )
    lines = [
        f"BARN worlds on the {result['plant']} plant, seed {result['seed']}, disturbance d1 "
        f"(overrides: {', '.join(result['overrides']) or 'none'}). BARN's score "
        f"success x OT / clip(AT, 2 OT, 8 OT), OT = optimal length / {TOP_SPEED:g} m/s (the "
        "Jackal's top speed; BARN's ceiling is 0.5, mjnav's robot plans at 0.6 m/s and scores "
        "0.3 on BARN's optimal path without a stop), AT the time the robot first came within "
        "the goal radius (loop.beta) of the goal, where BARN's run.py stops its clock (the run "
        "goes on to brake). A success a fallback planner carried counts in `success` and is "
        "named in the fallback columns.",
        "",
        head,
        "|" + "---|" * (head.count("|") - 1),
    ]
    for row, r in result["rows"].items():
        s = r["summary"]
        t = s["time_s_mean_success"]
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(s["outcomes"].items()))
        lines.append(
            f"| {row} | {s['worlds']} | {s['success']:.3f} | {s['collisions']:.3f} | {outcomes} "
            f"| {s['score_mean']:.3f} | {s['fallback_plans']} of {s['plans']} "
            f"({100 * s['fallback_share']:.1f}%) | {s['worlds_with_fallback']} "
            f"| {'-' if t is None else f'{t:.1f}'} | {s['min_clearance_m']:.3f} "
            f"| {s['clearance_violations']} |"
        )
    failed = [
        f"{row}: barn-{r['world']:03d} {r['outcome']}"
        for row, rr in result["rows"].items()
        for r in rr["runs"]
        if not r["success"]
    ]
    if failed:
        lines += ["", "Not reached: " + "; ".join(failed) + "."]
    return "\n".join(lines) + "\n"


def figure(result: dict[str, Any], path: Path) -> None:
    """Success and score against BARN's world index (easy to hard), one series per row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for row, r in result["rows"].items():
        w = np.array([x["world"] for x in r["runs"]])
        ok = np.array([float(x["success"]) for x in r["runs"]])
        sc = np.array([x["score"] for x in r["runs"]])
        k = min(25, len(w))
        smooth = np.convolve(ok, np.ones(k) / k, mode="same") if k else ok
        ax1.plot(w, smooth, label=f"{row} (running mean of {k})")
        ax2.plot(w, sc, ".", ms=3, label=row)
    ax1.set_ylabel("success")
    ax1.set_ylim(-0.05, 1.05)
    ax2.set_ylabel("BARN score")
    ax2.set_xlabel("BARN world index (ordered by difficulty)")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def load(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())
