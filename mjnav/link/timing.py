"""Timing shared by both ends of the serial link (docs/protocol.md): the 50 Hz period, the
watchdog, the period statistics of a send or arrival log, real-time scheduling, and the tie of
a child process (link, emulator, sweep worker) to the life of its parent, and (Linux) the
descendants of a process that are still alive, to check that tie."""

from __future__ import annotations

import ctypes
import math
import os
import signal
import sys
from pathlib import Path

import numpy as np

PERIOD = 0.02  # [s] wheel loop and telemetry (50 Hz)
WATCHDOG = 0.2  # [s] motors stop this long after the last valid Command
NOMINAL = 0.02  # [s] the host's command period, for the jitter statistic
WARMUP = 50  # [-] intervals left out of the period statistics (the first second of a link)


def period_stats(times: list[float], nominal: float = NOMINAL) -> dict[str, float]:
    """Mean period and the 99th percentile of |period - nominal| [s] of arrival/send times."""
    if len(times) < 2:
        return {"period_mean": math.nan, "period_p99_jitter": math.nan, "period_count": 0}
    dt = np.diff(np.asarray(times))
    return {
        "period_mean": float(dt.mean()),
        "period_p99_jitter": float(np.percentile(np.abs(dt - nominal), 99)),
        "period_count": int(dt.size),
    }


def realtime_priority() -> str:
    """Ask for SCHED_FIFO (what ros2_control asks for its loops), else a higher nice, and keep
    the garbage collector out of the 20 ms loop. Returns what was granted."""
    import gc

    gc.collect()
    gc.freeze()
    gc.disable()  # the loops allocate little; a full collection would cost a deadline
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        return "SCHED_FIFO"
    except (OSError, AttributeError):
        pass
    try:
        os.nice(-10)
        return "nice -10"
    except OSError:
        return "normal"


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def exit_with_parent(parent: int, *, quiet: bool = True) -> str:
    """Tie this (child) process to ``parent``: the kernel sends it SIGKILL the moment the parent
    dies, for any reason, SIGKILL included (Linux ``prctl(PR_SET_PDEATHSIG)``); elsewhere, and
    as a second line, callers also poll ``os.getppid()``. If the parent is already gone, exit
    now. ``quiet``: point the inherited stdout and stderr at /dev/null, so that a reader of the
    parent's output sees its end when the parent ends (the parent's records are on disk).
    Returns how the tie was made ("pdeathsig" or "poll")."""
    how = "poll"
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                how = "pdeathsig"
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # died before the tie was made
        os._exit(1)
    if quiet:
        null = os.open(os.devnull, os.O_WRONLY)
        for fd in (1, 2):
            os.dup2(null, fd)
        os.close(null)
    return how


def descendants(pid: int) -> set[int]:
    """Every descendant of ``pid``, from Linux's /proc (empty elsewhere)."""
    parents: dict[int, int] = {}
    proc = Path("/proc")
    for entry in proc.iterdir() if proc.is_dir() else ():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parents[int(entry.name)] = int(fields[1])
    out, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, p in parents.items() if p in frontier} - out
        out |= frontier
    return out


def alive(pid: int) -> bool:
    """Process ``pid`` runs (Linux /proc); a zombie has exited, only its parent's wait is
    missing."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
