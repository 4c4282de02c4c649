"""Typed exceptions. A user's mistake is a `UserError`; the CLI prints its one-line message."""

from __future__ import annotations

import os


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
