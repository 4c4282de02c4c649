"""``tracker.nmpc.solver = "sqp"``: the SQP with numba's Riccati QPs against the interior-point
solver (fatrop) on the problems a closed-loop run poses, its hand-over, its compiled and
interpreted QP data, and the closed loop."""

from __future__ import annotations

import inspect
import os
import shutil
from dataclasses import replace

import numpy as np
import pytest

from mjnav.build import build_navigator
from mjnav.config import load_config
from mjnav.control.nmpc import NMPCProblem
from mjnav.control.nmpc import sqp as sqp_module
from mjnav.loop import run_episode

pytestmark = pytest.mark.filterwarnings("ignore::numba.NumbaPerformanceWarning")
HAVE_CC = bool(shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc"))


@pytest.fixture(scope="module")
def recorded():
    """Every (parameters, initial guess) the reference tracker (fatrop) solved on paper-static,
    kinematic plant, d1, seed 0, in order, with fatrop's solutions."""
    over = ['plant.kind="kinematic"', 'disturbance.model="d1"', 'tracker.nmpc.solver="fatrop"']
    cfg = load_config("paper-static", over)
    nav = build_navigator(cfg, 0)
    ref = nav.tracker.problem
    assert ref.solver_name == "fatrop"
    got = []
    solve = ref.solve

    def keep(p, guess):
        sol = solve(p, guess)
        got.append((p.copy(), guess.copy(), sol))
        return sol

    ref.solve = keep
    run_episode(cfg, nav)
    return cfg, ref, got


def _sqp(cfg, ref, **kw):
    return NMPCProblem(replace(cfg.tracker.nmpc, solver="sqp", **kw), cfg.robot, ref.dt)


def test_the_sqp_reaches_fatrops_optimum_on_a_runs_problems(recorded):
    """The optimum is fatrop's at a tolerance of 1e-10 (at the tracker's own, fatrop stops up
    to 5e-4 from it in the first input on these problems)."""
    cfg, ref, got = recorded
    sqp = _sqp(cfg, ref)
    tight = NMPCProblem(replace(cfg.tracker.nmpc, tolerance=1e-10, max_iter=200), cfg.robot,
                        ref.dt)  # fmt: skip
    du, dj, statuses = [], [], []
    for p, guess, _ in got:
        a, b = tight.solve(p, guess), sqp.solve(p, guess)
        assert a.ok and b.ok
        du.append(float(np.max(np.abs(a.inputs[0] - b.inputs[0]))))
        dj.append(abs(a.cost - b.cost))
        statuses.append(b.status)
    assert len(got) > 150
    assert np.median(du) < 1e-5 and max(du) < 1e-4, (np.median(du), max(du))
    assert max(dj) < 1e-5  # J_min of eq. 24, relative
    assert all(s == "sqp converged" for s in statuses), sorted(set(statuses))
    assert sqp._variants[-1].handed_over == 0


def test_a_step_the_sqp_does_not_finish_is_fatrops_and_says_so(recorded):
    cfg, ref, got = recorded
    sqp = _sqp(cfg, ref, sqp_max_iter=1)
    p, guess, a = got[40]
    b = sqp.solve(p, guess)
    assert b.status.startswith("sqp max_iter; fatrop "), b.status
    assert b.ok and sqp._variants[-1].handed_over == 1
    np.testing.assert_allclose(b.inputs, a.inputs, atol=1e-12)  # fatrop, from the same guess


def test_interpreted_qp_data_give_the_compiled_solution(recorded, monkeypatch):
    """Compiled, the solve runs in one numba call (`sqp_loop.solve`, calling the C code);
    interpreted, in the SQP's Python loop: the same solves, step for step."""
    cfg, ref, got = recorded
    compiled = _sqp(cfg, ref)
    interpreted = _sqp(cfg, ref, codegen=False)
    if HAVE_CC:
        assert compiled._variants[-1].sqp.how.startswith("compiled")
        assert compiled._variants[-1].sqp._entry is not None  # the numba loop
    else:  # a machine without a C compiler: interpreted, said so
        assert compiled._variants[-1].sqp.how == "interpreted (no C compiler)"
    assert interpreted._variants[-1].sqp.how == "interpreted"
    assert interpreted._variants[-1].sqp._entry is None  # the Python loop
    for p, guess, _ in got[:30]:
        a, b = compiled.solve(p, guess), interpreted.solve(p, guess)
        np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-10)
        assert (a.status, a.iterations) == (b.status, b.iterations)
        sa, sb = compiled._variants[-1].sqp.stats(), interpreted._variants[-1].sqp.stats()
        assert sa["qp_iterations"] == sb["qp_iterations"]
    monkeypatch.setattr(sqp_module.shutil, "which", lambda *_a, **_k: None)
    none = _sqp(cfg, ref)
    assert none._variants[-1].sqp.how == "interpreted (no C compiler)"


@pytest.mark.slow
def test_the_sqp_drives_paper_static_to_the_target_on_both_plants():
    for plant in ("kinematic", "mujoco"):
        cfg = load_config(
            "paper-static",
            [f'plant.kind="{plant}"', 'disturbance.model="d1"', 'tracker.nmpc.solver="sqp"'],
        )
        ep = run_episode(cfg, build_navigator(cfg, 0))
        assert ep.outcome == "reached", (plant, ep.outcome)
        statuses = [info.get("status", "") for info in ep.tracker_info]
        assert sum(s.startswith("sqp converged") for s in statuses) >= 0.95 * len(statuses)


def test_the_warm_started_sqp_is_reproducible_and_a_reset_forgets(recorded):
    """The SQP starts each solve from the last one's multipliers: two solvers given the same
    sequence give the same solves to the bit, and a reset solver solves as a fresh one (the
    warm-up at construction leaves nothing behind)."""
    cfg, ref, got = recorded
    a, b = _sqp(cfg, ref), _sqp(cfg, ref)
    for p, guess, _ in got[:25]:
        x, y = a.solve(p, guess), b.solve(p, guess)
        assert np.array_equal(x.inputs, y.inputs) and x.iterations == y.iterations
    fresh = _sqp(cfg, ref)
    for var in b._variants:
        var.sqp.reset()
    p, guess, _ = got[60]
    x, y = fresh.solve(p, guess), b.solve(p, guess)
    assert np.array_equal(x.inputs, y.inputs) and x.iterations == y.iterations
    z = a.solve(p, guess)  # warm from got[24]: another path to the same optimum
    assert np.max(np.abs(z.inputs[0] - x.inputs[0])) < 1e-5


def test_an_error_inside_the_sqp_is_a_hand_over_not_an_exception(recorded, monkeypatch):
    cfg, ref, got = recorded
    sqp = _sqp(cfg, ref)
    var = sqp._variants[-1]

    class Broken:
        def __call__(self, **_kw):
            raise ZeroDivisionError("division by zero")

        def reset(self):
            pass

    monkeypatch.setattr(var, "sqp", Broken())
    p, guess, a = got[40]
    b = sqp.solve(p, guess)
    assert b.status.startswith("sqp error (ZeroDivisionError); fatrop "), b.status
    assert b.ok and var.handed_over == 1
    np.testing.assert_allclose(b.inputs, a.inputs, atol=1e-12)


def test_building_the_sqp_writes_nothing_into_the_working_directory(recorded, tmp_path,
                                                                     monkeypatch):  # fmt: skip
    """Parallel workers share a working directory (and a user's may not be writable): the
    generated C code goes to a temporary directory, the library to the cache."""
    cfg, ref, _ = recorded
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MJNAV_CACHE", str(tmp_path / "cache"))
    sqp = _sqp(cfg, ref)
    assert sqp._variants[-1].sqp.how.startswith("compiled" if HAVE_CC else "interpreted")
    assert [p.name for p in tmp_path.iterdir()] == (["cache"] if HAVE_CC else [])
    if HAVE_CC:
        assert len(list((tmp_path / "cache" / "casadi").glob("*.so"))) == 1


def test_the_qp_is_compiled_for_the_problems_stage_sizes(recorded):
    """The QP solver takes its stage sizes as tuple types (`riccati.stage_sizes`), so numba
    compiles it with them as constants: the solve that ran was typed with a 5-tuple and a
    4-tuple among its QP structure."""
    from numba import types

    from mjnav.control.nmpc.sqp_loop import solve

    cfg, ref, got = recorded
    sqp = _sqp(cfg, ref)
    p, guess, _ = got[0]
    assert sqp.solve(p, guess).ok
    inner = sqp._variants[-1].sqp
    sx, su = inner._structure[-2:]
    assert (len(sx), len(su)) == (inner.x_cols.shape[1], inner.u_cols.shape[1]) == (5, 4)
    if inner._entry is None:  # no C compiler: the Python loop calls qp_step itself
        from mjnav.control.nmpc.riccati import qp_step

        names = list(inspect.signature(qp_step.py_func).parameters)
        ran = [(sig[names.index("sx")], sig[names.index("su")]) for sig in qp_step.signatures]
    else:  # the sizes arrive in the QP structure, its last two items
        names = list(inspect.signature(solve.py_func).parameters)
        ran = [tuple(sig[names.index("structure")].types[-2:]) for sig in solve.signatures]
    sizes = [
        tuple(len(t) for t in pair)
        for pair in ran
        if all(isinstance(t, types.UniTuple) for t in pair)
    ]
    assert (5, 4) in sizes, sizes
