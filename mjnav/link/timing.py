"""Timing shared by both ends of the serial link (docs/protocol.md): the 50 Hz period, the
watchdog, the period statistics of a send or arrival log, real-time scheduling."""

from __future__ import annotations

import math
import os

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
