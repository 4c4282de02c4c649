"""`PaperPolicy`: the paper's navigator (Algorithm 1: the planner, the tracker, the replanning
rules of eqs. 17-19, the fallback) as a policy on `NavigateEnv`, so that a learned policy and
the paper's method meet on the same worlds, plants and metrics.

It is `mjnav.loop.run_episode` with the environment in the plant's place: the same parts
(`mjnav.build.build_deciders`, from the same seed's streams), fed the environment's own
perception (``env.unwrapped.seen``, the `mjnav.types.Perception` behind the observation),
deciding the same way; only the end differs: the environment ends a run at the brake radius,
where the loop brakes to a stop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjnav.build import build_deciders, component_rngs
from mjnav.loop import (
    Episode,
    EventLog,
    Navigator,
    deviation,
    hold_command,
    make_plan,
    why_replan,
)
from mjnav.types import Control, Plan


class PaperPolicy:
    """``policy(obs, info) -> action`` on a `NavigateEnv`; call ``reset(info)`` after each
    ``env.reset``. ``events`` holds what the loop would have logged (plans, replans, the
    tracker's rungs)."""

    def __init__(self, env: Any) -> None:
        self.env = env.unwrapped
        self.cfg = self.env.cfg
        self.nav: Navigator | None = None
        self.plan: Plan | None = None
        self.control: Control | None = None
        self.reason: str | None = "start"
        self.episode = Episode()
        self._log = EventLog(self.episode, None)

    @property
    def events(self) -> list[dict[str, Any]]:
        return self.episode.events

    def reset(self, info: dict[str, Any]) -> None:
        """New parts for the seed the environment was reset with."""
        around = self.env.nav
        planner, tracker, fallback = build_deciders(
            self.cfg, component_rngs(info["mjnav_seed"]), around
        )
        self.nav = Navigator(around.plant, around.sensing, planner, tracker, fallback)
        self.plan, self.control, self.reason = None, None, "start"
        self.episode = Episode()
        self._log = EventLog(self.episode, None)

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        if self.nav is None:
            raise RuntimeError("call policy.reset(info) after env.reset()")
        seen, t = self.env.seen, float(info["t"])
        if self.plan is not None and self.control is not None and self.reason is None:
            delta = deviation(self.plan, seen, t, self.cfg.loop)  # eq. 18 after the step
            self.reason = why_replan(self.cfg, self.control, self.plan, seen, delta, t)
            if self.reason is not None:
                self._log.event("replan", t, reason=self.reason, delta=delta)
        if self.reason is not None:  # Prediction (eqs. 4-19), the fallback if it fails
            plan = make_plan(
                self.nav, seen, t, self._log, self.reason, self.cfg.loop.fallback_renew
            )
            if plan is None:  # never drive blind: hold where it is (the evasive rung)
                self.control = None
                u, _ = hold_command(self.nav, seen, t, self._log)
                return u.astype(np.float32)
            self.plan, self.reason = plan, None
            self.episode.plans.append(plan)
            self.nav.tracker.reset(plan)
        self.control = self.nav.tracker.track(seen.pose, t, self.plan)  # eqs. 20-33
        for ev in self.control.events:
            self._log.event(ev.get("event", "tracker"), t,
                            **{k: v for k, v in ev.items() if k != "event"})  # fmt: skip
        u = np.zeros(2) if self.control.brake else self.control.u
        return np.asarray(u, dtype=np.float32)
