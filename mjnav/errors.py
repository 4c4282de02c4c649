"""Typed exceptions. A user's mistake is a `UserError`; the CLI prints its one-line message.
And Ctrl-C through CasADi's solvers (`watch_interrupts`)."""

from __future__ import annotations

import os
import signal
import threading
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

_interrupts = 0  # SIGINTs seen since `watch_interrupts`


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    global _interrupts
    _interrupts += 1
    raise KeyboardInterrupt


def watch_interrupts() -> None:
    """Count SIGINT from now on, keeping its effect (a KeyboardInterrupt), if SIGINT has
    Python's default handler and this is the main thread; otherwise do nothing (a handler of
    the user's is kept; off the main thread no handler can be set). Idempotent."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _on_sigint)


def interrupt_mark() -> int:
    """The SIGINTs seen so far (for `raise_if_interrupted_since`)."""
    return _interrupts


def raise_if_interrupted_since(seen: int) -> None:
    """Raise KeyboardInterrupt if a SIGINT came since ``seen = interrupt_mark()``: one that a
    solver swallowed (had it propagated, the caller would not be here)."""
    if _interrupts != seen:
        raise KeyboardInterrupt
