"""Typed exceptions. A user's mistake is a `UserError`; the CLI prints its one-line message.
And Ctrl-C through CasADi's solvers, finalisers and callbacks (`watch_interrupts`)."""

from __future__ import annotations

import _thread
import os
import signal
import sys
import threading
import time
from types import FrameType


class MjnavError(Exception):
    """Base of every mjnav exception."""


class UserError(MjnavError):
    """A mistake in the user's input: the CLI prints it on one line and exits with code 2."""


def short(value: object, limit: int = 80) -> str:
    """``repr`` of a user's value for a one-line message: numbers of more than 16 characters in
    6 significant digits, containers element by element, the whole cut at ``limit`` chars."""
    if isinstance(value, bool) or value is None:
        text = repr(value)
    elif isinstance(value, int) and len(str(abs(value))) > 16:  # float() may overflow
        digits = str(abs(value))
        mantissa = (digits[0] + "." + digits[1:6]).rstrip("0").rstrip(".")
        text = ("-" if value < 0 else "") + f"{mantissa}e+{len(digits) - 1:02d}"
    elif isinstance(value, int | float):
        text = repr(value)
        if len(text) > 16:
            text = f"{value:.6g}"
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(short(v, limit) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{k}: {short(v, limit)}" for k, v in value.items()) + "}"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class ConfigError(UserError):
    """A configuration value is malformed, unknown, of the wrong type or out of range.

    The message names the file, the key path, the value (shortened, `short`) and what is
    allowed.
    """

    def __init__(self, source: str, key: str, value: object, allowed: str) -> None:
        self.source = source
        self.key = key
        self.value = value
        self.allowed = allowed
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where} = {short(value)}: {allowed}")


class NotAvailableError(UserError):
    """A CLI choice names a component that is not built yet."""


class PlanningFailure(MjnavError):
    """A planner could not produce a plan; subclasses say why, so the caller can act."""


class StartOccupied(PlanningFailure):
    """The start cell is inside an (inflated) obstacle."""


class GoalOccupied(PlanningFailure):
    """The goal cell is inside an (inflated) obstacle."""


class NoValidPath(PlanningFailure):
    """No collision-free path connects start and goal."""


class PlannerTimedOut(PlanningFailure):
    """Planning ran past its time budget (eq. 17)."""


class LocalizationLost(MjnavError):
    """The particle filter stayed lost (mjnav.sensing.particle_filter) past its time limit."""


def strict() -> bool:
    """``MJNAV_STRICT=1`` (the test suite sets it): a component that would turn an unexpected
    exception into a logged safe stop (a solver wrapper, a tracker) raises it instead, so that
    a bug in mjnav fails loudly. Off by default: a robot never drives on after an exception."""
    return os.environ.get("MJNAV_STRICT", "") not in ("", "0")


# --------------------------------------------------------------------------- Ctrl-C
# CasADi looks for an interrupt while it solves and, when it finds one, ends the solve as a
# failed one instead of raising: ipopt returns ``NonIpopt_Exception_Thrown`` after a
# ``WARNING("KeyboardInterruptException")``, and the KeyboardInterrupt never reaches Python. A
# run would take that for a solver failure, fall back and drive on: Ctrl-C lost. So SIGINT is
# counted, and a caller of a CasADi solve raises the KeyboardInterrupt itself when the count
# moved during the call:
#
#     seen = interrupt_mark()
#     solver(...)                        # may swallow a Ctrl-C
#     raise_if_interrupted_since(seen)   # KeyboardInterrupt if one came
#
# And CPython drops an exception raised in a finaliser (a ``__del__``, a weakref callback, during
# a garbage collection) or in a ctypes callback: it reports "Exception ignored ..." through
# `sys.unraisablehook` and goes on. A Ctrl-C whose handler ran there was lost. A cold numba
# compile runs llvmlite's ``__del__`` by the thousand, and LLVM calls numba's object-cache
# notification (``ExecutionEngine._raw_object_cache_notify``) through ctypes: a serial run lost
# a Ctrl-C in that callback and compiled on for more than 10 s. The hook below delivers such a
# Ctrl-C again, a moment later, to the code that was interrupted (again if it lands in another
# finaliser or callback).
#
# A Ctrl-C in the middle of a numba compile is not a clean one either: numba may turn the
# KeyboardInterrupt into an error of its own ("RuntimeError: no compiled object yet for ..."),
# and the half-built LLVM objects can crash the interpreter's exit (SIGSEGV after the run had
# stopped). The handler notes that it cut a compile (`interrupted_a_compile`); the CLI takes
# an error after a Ctrl-C for the Ctrl-C, and after a cut compile leaves without the teardown.

_interrupts = 0  # SIGINTs seen since `watch_interrupts`
_redelivering = False  # the next SIGINT handler call is `_redeliver`'s, not a new Ctrl-C
_raised_for = 0  # the count when `raise_if_interrupted_since` last raised one
_cut_a_compile = False  # a SIGINT came while this thread held numba's compiler lock
_next_unraisable_hook = sys.unraisablehook  # the hook `_on_unraisable` passes the rest to
REDELIVERY_DELAY = 0.02  # s: for the finaliser or callback to return before the re-delivery


def _numba_compiling() -> bool:
    """This thread holds numba's compiler lock (numba is not imported: no)."""
    lock = getattr(sys.modules.get("numba.core.compiler_lock"), "global_compiler_lock", None)
    return lock is not None and lock.is_locked()


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    global _interrupts, _redelivering, _cut_a_compile
    _cut_a_compile = _cut_a_compile or _numba_compiling()
    if _redelivering:
        _redelivering = False
    else:
        _interrupts += 1
    raise KeyboardInterrupt


def _redeliver(main: int, dropped: int) -> None:
    """(On a thread of its own.) Send SIGINT to the main thread again (a signal, so that it
    also ends a blocking call there): it runs `_on_sigint` at its next bytecode, by then
    outside the hook that dropped the first one. Not if `raise_if_interrupted_since` raised
    the dropped Ctrl-C meanwhile: a second one would cut the clean-up that it started."""
    global _redelivering
    time.sleep(REDELIVERY_DELAY)
    if _raised_for >= dropped:
        return
    _redelivering = True
    signal.pthread_kill(main, signal.SIGINT)


def _on_unraisable(unraisable: sys.UnraisableHookArgs) -> None:
    """`sys.unraisablehook`: a KeyboardInterrupt of `_on_sigint`'s that CPython drops is
    delivered again; anything else goes to the hook that was there before."""
    if (
        unraisable.exc_type is not None
        and issubclass(unraisable.exc_type, KeyboardInterrupt)
        and signal.getsignal(signal.SIGINT) is _on_sigint
        and threading.current_thread() is threading.main_thread()
    ):
        args = (threading.main_thread().ident, _interrupts)
        _thread.start_new_thread(_redeliver, args)  # and no bytecode after it: see _redeliver
        return
    _next_unraisable_hook(unraisable)


def watch_interrupts() -> None:
    """Count SIGINT from now on, keeping its effect (a KeyboardInterrupt, delivered again if a
    finaliser or a ctypes callback drops it), if SIGINT has Python's default handler and this
    is the main thread; otherwise do nothing (a handler of the user's is kept; off the main
    thread no handler can be set). Idempotent."""
    global _next_unraisable_hook
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)
    if signal.getsignal(signal.SIGINT) is _on_sigint and sys.unraisablehook is not _on_unraisable:
        _next_unraisable_hook = sys.unraisablehook
        sys.unraisablehook = _on_unraisable


def interrupted_a_compile() -> bool:
    """A SIGINT (counted by `watch_interrupts`) came in the middle of a numba compile."""
    return _cut_a_compile


def interrupt_mark() -> int:
    """The SIGINTs seen so far (for `raise_if_interrupted_since`)."""
    return _interrupts


def raise_if_interrupted_since(seen: int) -> None:
    """Raise KeyboardInterrupt if a SIGINT came since ``seen = interrupt_mark()``: one that a
    solver swallowed (had it propagated, the caller would not be here)."""
    global _raised_for
    if _interrupts != seen:
        _raised_for = _interrupts
        raise KeyboardInterrupt
