"""Ctrl-C through CasADi's solvers (`mjnav.errors.watch_interrupts`): CasADi ends a solve it finds
interrupted as a failed solve, without raising; the NMPC's and OPTI's callers raise the
KeyboardInterrupt again, so a run stops instead of falling back and driving on."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from mjnav.config import NMPCConfig, RobotConfig
from mjnav.control.nmpc import NMPCProblem
from mjnav.control.nmpc.problem import N_DIST
from mjnav.errors import interrupt_mark, raise_if_interrupted_since, watch_interrupts


@pytest.fixture
def watched():
    """`watch_interrupts` in this test only: Python's default SIGINT handler before and after."""
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    watch_interrupts()
    yield
    signal.signal(signal.SIGINT, before)


def _raise_sigint_and_spin() -> None:
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(1000):  # Python runs the handler between two bytecodes
        pass


def _swallowing_solve(*_args) -> None:
    """What CasADi does with a Ctrl-C in a solve: it sees it, and returns a failed solve."""
    try:
        _raise_sigint_and_spin()
    except KeyboardInterrupt:
        return


class _Swallowing:
    lbg = ubg = np.zeros(0)

    def __call__(self, p, guess):
        _swallowing_solve()

    def stats(self):
        return {"success": False, "return_status": "NonIpopt_Exception_Thrown"}


class _SwallowingThenRaising(_Swallowing):
    def __call__(self, p, guess):
        _swallowing_solve()
        raise RuntimeError("Error in Function::call for 'nmpc' [FatropInterface]")


def test_casadi_swallows_a_ctrl_c_and_the_count_raises_it_again(watched):
    import casadi as ca

    n = 200
    x = ca.MX.sym("x", n)
    g = ca.vertcat(*[ca.sin(x[i]) * x[(i + 1) % n] - 0.3 for i in range(n)])
    nlp = {"x": x, "f": ca.sumsqr(x - 1) + ca.sum1(ca.cos(3 * x) ** 2), "g": g}
    opts = {"max_iter": 100000, "tol": 1e-14, "print_level": 0, "sb": "yes"}
    opts["hessian_approximation"] = "limited-memory"  # slow on purpose: seconds, not 0.1 s
    solver = ca.nlpsol("slow", "ipopt", nlp, {"print_time": False, "ipopt": opts})
    timer = threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT))
    seen = interrupt_mark()
    with pytest.raises(KeyboardInterrupt):
        timer.start()
        solver(x0=np.random.default_rng(0).normal(size=n), lbg=0, ubg=0)
        # here only if CasADi swallowed it (else KeyboardInterrupt came out of the call)
        assert solver.stats()["return_status"] == "NonIpopt_Exception_Thrown"
        assert interrupt_mark() == seen + 1
        raise_if_interrupted_since(seen)
    timer.join()


@pytest.mark.parametrize("variant", [_Swallowing, _SwallowingThenRaising])
def test_nmpc_solve_raises_a_ctrl_c_its_solver_swallowed(watched, monkeypatch, variant):
    problem = NMPCProblem(NMPCConfig(), RobotConfig(), 0.1, solver="fatrop")
    n = problem.n
    z = np.column_stack([0.05 * np.arange(n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    v = np.tile([0.5, 0.0], (n, 1))
    p = problem.params(np.zeros(3), np.zeros(2), z, v, np.zeros(N_DIST), np.zeros((0, 3)))
    guess = problem.initial_guess(np.zeros(3), np.zeros(2), z, v)
    assert problem.solve(p, guess).success  # the real solver, no Ctrl-C: solved
    monkeypatch.setattr(problem, "_variant_for", lambda _p: variant())
    with pytest.raises(KeyboardInterrupt):
        problem.solve(p, guess)


def test_watch_keeps_a_users_handler():
    before = signal.getsignal(signal.SIGINT)
    mine = lambda signum, frame: None  # noqa: E731
    signal.signal(signal.SIGINT, mine)
    try:
        watch_interrupts()
        assert signal.getsignal(signal.SIGINT) is mine
    finally:
        signal.signal(signal.SIGINT, before)


def test_watch_off_the_main_thread_does_nothing():
    before = signal.getsignal(signal.SIGINT)
    errors: list[BaseException] = []

    def off_main():
        try:
            watch_interrupts()
        except BaseException as exc:  # signal.signal would raise ValueError here
            errors.append(exc)

    t = threading.Thread(target=off_main)
    t.start()
    t.join()
    assert errors == [] and signal.getsignal(signal.SIGINT) is before


def test_the_opti_planner_raises_a_ctrl_c_ipopt_swallowed(watched, monkeypatch):
    import casadi as ca

    from mjnav.config import load_config
    from mjnav.planning import AStarPlanner
    from mjnav.planning.opti import OptiPlanner, OptiSolveFailed
    from mjnav.sensing.truth import scene_at
    from mjnav.world import World

    cfg = load_config("paper-static", ['planner.kind="opti"', "planner.opti.max_iter=1"])
    scene = scene_at(World(cfg.world), 0.0)
    astar = AStarPlanner(cfg.planner.astar, cfg.robot, cfg.planner.dt, cfg.sensing.max_range)
    planner = OptiPlanner(cfg.planner.opti, cfg.robot, cfg.planner.dt, 10.0, astar)
    start = np.asarray(cfg.world.start, float)
    with pytest.raises(OptiSolveFailed):  # no Ctrl-C: ipopt's failure is the planner's
        planner.plan(start, 0.0, scene)
    solve = ca.Opti.solve

    def swallowing(self):
        _swallowing_solve()
        return solve(self)  # fails (max_iter = 1) and raises, as an interrupted solve does

    monkeypatch.setattr(ca.Opti, "solve", swallowing)
    with pytest.raises(KeyboardInterrupt):
        planner.plan(start, 0.0, scene)


def test_a_ctrl_c_swallowed_anywhere_in_a_step_stops_the_run_at_the_next_step(watched):
    """Whatever takes a Ctrl-C without raising (a solver, a library), the loop raises it at its
    next step: the run stops instead of driving on."""
    from mjnav.build import build_navigator
    from mjnav.config import load_config
    from mjnav.loop import run_episode

    cfg = load_config(
        "paper-static",
        ['plant.kind="kinematic"', 'planner.kind="astar"', 'tracker.kind="pid"'],
    )
    nav = build_navigator(cfg, 0)
    track, steps = nav.tracker.track, []

    def swallowing_track(*args):
        steps.append(1)
        if len(steps) == 5:
            _swallowing_solve()  # the tracker takes the Ctrl-C and returns its command
        return track(*args)

    nav.tracker.track = swallowing_track
    with pytest.raises(KeyboardInterrupt):
        run_episode(cfg, nav)
    assert len(steps) == 5  # no step after the one that swallowed it
    full = run_episode(cfg, build_navigator(cfg, 0))  # no Ctrl-C: the run as ever
    assert full.outcome == "reached" and len(full.times) > 50


def test_a_ctrl_c_swallowed_while_the_navigator_was_built_stops_the_run(watched, monkeypatch):
    """A Ctrl-C that CasADi takes while it builds a solver (before the first step) stops the
    run at its first step."""
    from mjnav import build
    from mjnav.config import load_config
    from mjnav.loop import run_episode

    cfg = load_config(
        "paper-static",
        ['plant.kind="kinematic"', 'planner.kind="astar"', 'tracker.kind="pid"'],
    )
    deciders = build.build_deciders

    def swallowing_deciders(*args):
        _swallowing_solve()
        return deciders(*args)

    monkeypatch.setattr(build, "build_deciders", swallowing_deciders)
    nav = build.build_navigator(cfg, 0)
    track, steps = nav.tracker.track, []
    nav.tracker.track = lambda *args: steps.append(1) or track(*args)
    with pytest.raises(KeyboardInterrupt):
        run_episode(cfg, nav)
    assert steps == []


# A Ctrl-C whose handler runs inside a finaliser or a ctypes callback: CPython drops the
# KeyboardInterrupt there ("Exception ignored in ...", "Exception ignored on calling ctypes
# callback function") and goes on. A cold numba compile runs llvmlite's __del__ by the thousand
# and LLVM calls numba's object-cache notification through ctypes; a serial run went on
# compiling for more than 10 s after a Ctrl-C lost in that callback.
_FINALISER_SCRIPT = """
import ctypes, gc, os, signal, sys, threading, time
if sys.argv[1] != "plain":
    from mjnav.errors import interrupt_mark, raise_if_interrupted_since, watch_interrupts
    watch_interrupts()
    seen = interrupt_mark()
def slow():  # bytecode for 0.3 s: the handler runs here
    t = time.monotonic()
    while time.monotonic() - t < 0.3:
        pass
class Slow:
    def __del__(self):
        slow()
class Failing:
    def __del__(self):
        raise ValueError("not an interrupt")
def cycle(cls, n):
    for _ in range(n):
        a = cls(); a.self = a  # freed by the collector only
gc.disable()
cycle(Failing, 1)
gc.collect()  # an exception that is not a Ctrl-C: reported as ever
where = sys.argv[2]  # "callback", or the number of finalisers
cycle(Slow, 0 if where == "callback" else int(where))
callback = ctypes.CFUNCTYPE(None)(slow)
threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT)).start()
t = time.monotonic()
try:
    callback() if where == "callback" else gc.collect()  # C calling Python, as LLVM does
    if sys.argv[1] == "checked":
        raise_if_interrupted_since(seen)  # the loop's check, before the re-delivery comes
    time.sleep(float(sys.argv[3]))  # a blocking call: a re-delivered Ctrl-C ends it too
    print("no KeyboardInterrupt")
except KeyboardInterrupt:
    count = interrupt_mark() if sys.argv[1] != "plain" else -1
    time.sleep(0.5)  # the clean-up: a second KeyboardInterrupt would cut it
    print(f"KeyboardInterrupt after {time.monotonic() - t:.2f} s, count {count}")
"""


@pytest.mark.parametrize("where", ["1", "5", "callback"])
def test_a_ctrl_c_a_finaliser_or_callback_dropped_is_delivered_again(where):
    def run(mode: str, sleep: float) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-c", _FINALISER_SCRIPT, mode, where, str(sleep)]
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{mode}: the Ctrl-C was lost (still running 60 s after it)")

    plain = run("plain", 0.5)  # CPython alone: the Ctrl-C is lost
    assert plain.stdout.strip() == "no KeyboardInterrupt"
    assert plain.stderr.count("Exception ignored") == 2  # the ValueError and the Ctrl-C
    assert "KeyboardInterrupt" in plain.stderr
    watched = run("watched", 600.0)  # ended by the Ctrl-C (else the run's timeout fails this)
    found = re.fullmatch(r"KeyboardInterrupt after [0-9.]+ s, count 1", watched.stdout.strip())
    assert found, watched.stdout + watched.stderr
    assert "ValueError: not an interrupt" in watched.stderr  # other exceptions: reported
    assert watched.stderr.count("Exception ignored") == 1  # the Ctrl-C: not reported
    checked = run("checked", 600.0)  # raised by the check: not delivered a second time
    found = re.fullmatch(r"KeyboardInterrupt after [0-9.]+ s, count 1", checked.stdout.strip())
    assert found and checked.stderr.count("Exception ignored") == 1, checked.stderr


def test_a_ctrl_c_in_a_numba_compile_is_noted(watched, monkeypatch):
    from numba.core.compiler_lock import global_compiler_lock

    from mjnav import errors

    monkeypatch.setattr(errors, "_cut_a_compile", False)
    with pytest.raises(KeyboardInterrupt):
        _raise_sigint_and_spin()
    assert not errors.interrupted_a_compile()  # not in a compile: a Ctrl-C as any
    with pytest.raises(KeyboardInterrupt), global_compiler_lock:
        _raise_sigint_and_spin()
    assert errors.interrupted_a_compile()

    from mjnav import cli

    def interrupted(_args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "cmd_run", interrupted)
    assert cli.main(["run", "paper-static"]) == 130  # main(argv): the caller's process lives on


def test_an_error_a_ctrl_c_caused_ends_the_command_as_the_ctrl_c(watched, monkeypatch, capsys):
    """numba, cut by a Ctrl-C in a compile, raises "RuntimeError: no compiled object yet"; the
    CLI reports the interrupt (exit 130), not a traceback (exit 1). Without a Ctrl-C the
    error is an error."""
    from mjnav import cli

    def cut(_args):
        _swallowing_solve()  # the Ctrl-C, taken by the library
        raise RuntimeError("no compiled object yet for <Library '_segment_ok'>")

    monkeypatch.setattr(cli, "cmd_run", cut)
    assert cli.main(["run", "paper-static"]) == 130
    assert capsys.readouterr().err.splitlines() == [
        "mjnav: interrupted; finished runs are on disk",
        "mjnav: (the Ctrl-C cut short: RuntimeError: no compiled object yet for "
        "<Library '_segment_ok'>)",
    ]

    def failing(_args):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "cmd_run", failing)
    with pytest.raises(RuntimeError, match="a bug"):
        cli.main(["run", "paper-static"])


_CUT_COMPILE_SCRIPT = """
import atexit, os, signal, sys
from numba.core.compiler_lock import global_compiler_lock
from mjnav import cli
atexit.register(print, "teardown")
where = sys.argv[1]
def compiling(_args):
    with global_compiler_lock if where == "compile" else open(os.devnull):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(1000):
            pass
cli.cmd_run = compiling
sys.argv[1:] = ["run", "paper-static"]
sys.exit(cli.main())  # the process is the command's, as the `mjnav` script's is
"""


@pytest.mark.parametrize("where", ["compile", "elsewhere"])
def test_a_ctrl_c_that_cut_a_compile_leaves_without_the_teardown(where):
    """After a Ctrl-C in a numba compile the interpreter's teardown could crash (SIGSEGV) in
    the half-built LLVM objects: the CLI exits 130 at once. Elsewhere it returns as ever, and
    so does `main(argv)` called in a process of the caller's (the tests above)."""
    cmd = [sys.executable, "-c", _CUT_COMPILE_SCRIPT, where]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 130, done.stderr
    assert done.stderr == "mjnav: interrupted; finished runs are on disk\n"
    assert done.stdout == ("" if where == "compile" else "teardown\n")
