"""M8 sweeps: identical per-run metrics for any engine and worker count; resumable."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from mjnav.cli import main
from mjnav.errors import ConfigError, UserError
from mjnav.record import MARKER
from mjnav.study.sweep import deterministic, load_sweep, mean_ci, run_sweep, seed_list

GRID = """
[sweep]
name = "small"
scenarios = ["paper-static", "paper-dynamic"]
planners = ["astar", "rfnn"]
trackers = ["pid"]
plants = ["kinematic"]
disturbances = ["d1"]
seeds = 3
root_seed = 7
# a generous plan budget: a plan's outcome must not depend on how loaded the machine is
set = ["scenario.time_limit=15", "planner.rfnn.time_budget=30"]
"""


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "small.toml"
    path.write_text(GRID)
    return load_sweep(path)


@pytest.fixture(scope="module")
def one_worker(grid, tmp_path_factory):
    out = tmp_path_factory.mktemp("w1")
    return out, run_sweep(grid, out, workers=1)


def test_seeds_derive_from_one_root():
    a = seed_list(7, 3)
    assert a == seed_list(7, 3)
    assert seed_list(7, 5)[:3] == a  # adding seeds keeps the first ones
    assert seed_list(8, 3) != a
    assert len(set(a)) == 3


def test_grid_has_every_cell(grid):
    runs = grid.runs()
    assert len(runs) == 2 * 2 * 3
    assert len({r.cell for r in runs}) == 4
    assert {r.seed for r in runs} == set(seed_list(7, 3))  # common seeds across cells
    assert 'planner.kind="rfnn"' in runs[3].overrides


@pytest.mark.slow
def test_two_workers_give_identical_per_run_metrics(grid, one_worker, tmp_path):
    out1, s1 = one_worker
    s2 = run_sweep(grid, tmp_path, workers=2)
    assert s1["runs_new"] == s2["runs_new"] == 12
    a = [deterministic(r) for r in s1["runs"]]
    b = [deterministic(r) for r in s2["runs"]]
    assert a == b
    assert len({r["path_length_m"] for r in s1["runs"]}) > 1  # the seeds do differ
    # the aggregate of the deterministic metrics is the same too
    for cell, agg in s1["cells"].items():
        assert agg["path_length_m"] == s2["cells"][cell]["path_length_m"]
        assert agg["n"] == 3
    table = (out1 / "table.md").read_text()
    assert "paper-dynamic/rfnn-pid-kinematic-d1 | 3 |" in table
    assert json.loads((out1 / "results.json").read_text())["runs_total"] == 12


@pytest.mark.slow
def test_interrupted_sweep_reruns_only_missing(grid, one_worker, tmp_path):
    out, s1 = one_worker
    import shutil

    shutil.copytree(out, tmp_path, dirs_exist_ok=True)
    missing = [s1["runs"][k] for k in (1, 6, 11)]
    for r in missing:
        (tmp_path / r["cell"] / f"seed-{r['index']}" / MARKER).unlink()
    before = {
        p: p.stat().st_mtime_ns for p in tmp_path.glob("*/*/seed-*/result.json") if p.exists()
    }
    new = []
    s2 = run_sweep(grid, tmp_path, workers=2, on_run=new.append)
    assert s2["runs_new"] == 3 and s2["runs_skipped"] == 9
    assert sorted((m["cell"], m["index"]) for m in new) == sorted(
        (r["cell"], r["index"]) for r in missing
    )
    changed = [p for p, t in before.items() if p.stat().st_mtime_ns != t]
    assert len(changed) == 3
    assert [deterministic(r) for r in s2["runs"]] == [deterministic(r) for r in s1["runs"]]
    s3 = run_sweep(grid, tmp_path, workers=2)  # all complete: nothing runs
    assert s3["runs_new"] == 0 and s3["runs_skipped"] == 12


def test_mean_ci_matches_student_t():
    m, h = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert m == pytest.approx(2.5)
    # t_{0.975, 3} = 3.182446; s = 1.290994
    assert h == pytest.approx(3.182446 * 1.290994 / 2, rel=1e-5)
    m1, h1 = mean_ci([5.0])
    assert m1 == 5.0 and np.isnan(h1)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[sweep]\nscenarios = ["paper-static"]\nseed = 3\n', "sweep.seed = 3: unknown key"),
        ('[sweep]\nscenarios = ["paper-static"]\nseeds = 0\n', "sweep.seeds = 0: allowed: >= 1"),
        ("[sweep]\nseeds = 2\n", "sweep.scenarios = None: required"),
        ('[sweep]\nscenarios = ["paper-static"]\nplanners = ["magic"]\n', "planner.kind"),
        ('[sweep]\nscenarios = ["paper-static"]\nengine = "slurm"\n', "allowed: local, ray"),
        ('[sweep]\nscenarios = "paper-static"\n', "expected an array"),
    ],
)
def test_validation_errors_are_one_line(write_toml, capsys, text, needle):
    path = write_toml(text, "bad.toml")
    with pytest.raises(UserError) as exc:
        load_sweep(path)
    assert needle in str(exc.value)
    assert main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mjnav: error: ")


def test_config_error_type(write_toml):
    with pytest.raises(ConfigError):
        load_sweep(write_toml('[sweep]\nscenarios = ["paper-static"]\nworkers = 0\n', "w.toml"))


@pytest.mark.slow
def test_cli_sweep_prints_table_and_resumes(write_toml, tmp_path, capsys):
    path = write_toml(
        '[sweep]\nscenarios = ["paper-static"]\nplanners = ["astar"]\ntrackers = ["pid"]\n'
        'plants = ["kinematic"]\nseeds = 2\nset = ["scenario.time_limit=5"]\n',
        "cli.toml",
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--workers", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| paper-static/astar-pid-kinematic-default | 2 |" in text
    assert "2 run(s) done, 0 already complete" in text
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    assert "0 run(s) done, 2 already complete" in capsys.readouterr().out


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="ray is installed")
def test_ray_engine_without_ray_is_one_line(grid, tmp_path):
    with pytest.raises(UserError, match="Ray is not installed"):
        run_sweep(grid, tmp_path, engine="ray")


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_ray_engine_gives_identical_per_run_metrics(grid, one_worker, tmp_path):
    _, s1 = one_worker
    s2 = run_sweep(grid, tmp_path, workers=2, engine="ray")
    assert s2["runs_new"] == 12
    assert [deterministic(r) for r in s2["runs"]] == [deterministic(r) for r in s1["runs"]]
