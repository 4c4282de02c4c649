"""The navigation loop of Algorithm 1.

    while the robot is farther than beta from the target:
        plan (predict)                               planner.plan   (fallback: A*)
        while Delta < Delta_bound and the plan lasts:
            track                                    tracker.track
            act                                      plant.step
            sense + locate                           sensing.sense
            update Delta (eq. 18)
    brake inside beta

As in Algorithm 1, the beta test is the outer loop's: it is made whenever the inner tracking
loop ends (the plan ran out, Delta left its bound, the plan is blocked, the tracker asked), so
the robot follows its plan to the plan's end before it brakes; a plan that ends within beta
of the target ends the run with the plan's terminal error (Tables 2 and 4).
``loop.brake_on_entry = true`` brakes as soon as the robot is within beta instead.

Components meet the loop through one verb each; the loop never reads ground truth except to
log it and to detect collisions and the time limit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mjnav.config import Config, LoopConfig
from mjnav.control.base import Tracker
from mjnav.errors import (
    LocalizationLost,
    PlanningFailure,
    interrupt_mark,
    raise_if_interrupted_since,
    watch_interrupts,
)
from mjnav.maps.field import DistanceField, field_along_plan
from mjnav.planning.base import Planner
from mjnav.plants.base import Plant
from mjnav.record import RunRecord
from mjnav.sensing.base import Sensing
from mjnav.types import Control, Outcome, Perception, Plan, PlantState, wrap_angle

STOPPED_SPEED = 1e-3  # [m/s, rad/s] "stopped": the brake holds until then; the success test
HOLD_S = 60.0  # [s] the length of the plan that holds the robot where it is (no plan found)
HOLD_STILL = 0.01  # [m/s, rad/s] a holding command below this is a brake


def deviation(plan: Plan, seen: Perception, t: float, loop: LoopConfig) -> float:
    """Delta of eq. 18: quadratic form of planned minus measured y, Q_Delta switched by
    proximity (``near_distance``) to the target or an obstacle."""
    e = plan.measurement_at(t) - seen.y
    e[1], e[3] = wrap_angle(e[1]), wrap_angle(e[3])
    near = min(seen.y[0], seen.y[2]) < loop.near_distance
    q = np.asarray(loop.q_delta_near if near else loop.q_delta_far)
    return float(e @ (q * e))


def _warm_up() -> None:
    if not field_along_plan.signatures:
        z = np.zeros(2)
        field_along_plan(z, np.zeros((2, 3)), z, np.zeros((2, 2)), 0.0, 0.0, 1.0)


def blocked_ahead(
    plan: Plan, seen: Perception, t: float, horizon: float, radius: float, predict: bool = True
) -> bool:
    """True when the plan's next ``horizon`` seconds pass closer than ``radius`` to an obstacle
    surface: the static world as sensed now, each moving obstacle where its sensed velocity
    takes it by then (a moving obstacle crossed the plan; a plan that passes where one is now
    but will have left is not blocked)."""
    scene = seen.scene
    if horizon <= 0 or (not scene.obstacles and scene.field is None):
        return False  # (an online map's obstacles are all in its field)
    ts = np.arange(t, min(t + horizon, plan.t_end) + 1e-9, 0.1)
    fast = (
        type(scene.field) is DistanceField
        and len(plan.times) > 1
        and len(ts) > 0
        and plan.times.dtype == plan.states.dtype == scene.field.values.dtype == np.float64
    )
    if fast:  # the positions and the field there in one kernel (the same numbers)
        f = scene.field
        times, states, _ = plan.contiguous
        x, y, d, fast = field_along_plan(
            times,
            states,
            ts,
            np.ascontiguousarray(f.values, dtype=float),
            float(f.x0),
            float(f.y0),
            float(f.res),
        )
    if not fast:
        pts = plan.states_at(ts)[:, :2]
        x, y = pts[:, 0], pts[:, 1]
        d = np.full(len(ts), np.inf)
        if scene.field is not None:  # the field for the static ones
            d = np.minimum(d, scene.field.obstacle_distance(x, y))
    vel = scene.dynamic_velocities() if predict else None
    for k, sh in enumerate(scene.dynamic()):
        v = np.zeros(2) if vel is None else np.asarray(vel[k], dtype=float)
        dx, dy = v[0] * (ts - scene.t), v[1] * (ts - scene.t)
        d = np.minimum(d, sh.signed_distance(x - dx, y - dy))  # the shape moved by (dx, dy)
    return bool((d < radius).any())


@dataclass
class Episode:
    """What one run produced, kept in memory for the metrics (the record has it on disk)."""

    outcome: Outcome = Outcome.RUNNING
    times: list[float] = field(default_factory=list)  # [s] after each step
    poses: list[np.ndarray] = field(default_factory=list)
    estimates: list[np.ndarray] = field(default_factory=list)  # sensing's pose after each step
    references: list[np.ndarray] = field(default_factory=list)
    velocities: list[np.ndarray] = field(default_factory=list)
    control_ms: list[float] = field(default_factory=list)
    deltas: list[float] = field(default_factory=list)  # Delta of eq. 18 after each step
    tracker_info: list[dict[str, Any]] = field(default_factory=list)  # Control.info per step
    plans: list[Plan] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    wall_time_s: float = 0.0
    final_pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    final_speed: float = 0.0  # [m/s or rad/s] largest body speed after the last step
    final_t: float = 0.0
    link: dict[str, Any] = field(default_factory=dict)  # serial plant: link statistics


@dataclass
class Navigator:
    """The parts Algorithm 1 wires together. ``fallback`` plans when ``planner`` fails."""

    plant: Plant
    sensing: Sensing
    planner: Planner
    tracker: Tracker
    fallback: Planner | None = None
    fallback_streak: int = 0  # fallback plans in a row (`make_plan`'s back-off)
    interrupts: int | None = None  # SIGINTs counted before it was built (`watch_interrupts`)


class EventLog:
    """The run's events and steps, in memory (the episode) and in the record as they come."""

    def __init__(self, ep: Episode, record: RunRecord | None) -> None:
        self.ep, self.record = ep, record

    def event(self, kind: str, t: float, **data: Any) -> None:
        rec = {"t": t, "event": kind, **data}
        self.ep.events.append(rec)
        if self.record:
            self.record.event(rec)

    def step(self, rec: dict[str, Any]) -> None:
        if self.record:
            self.record.step(rec)


def make_plan(
    nav: Navigator,
    seen: Perception,
    t: float,
    log: EventLog,
    reason: str,
    renew_fallback: float = 0.0,
) -> Plan | None:
    """Prediction of Algorithm 1: the planner's plan, the fallback's when it fails (logged),
    None when both fail. A fallback's plan is renewed ``renew_fallback`` [s] after it starts
    (``loop.fallback_renew``; 0: never), so that the planner is asked again and the fallback
    carries the robot only as far as it must; twice as long after each fallback plan in a row
    (where the planner keeps failing, asking it every second made the robot switch between
    the two planners' plans: BARN 55 with the online map, 43 times, then a collision)."""
    for planner in (nav.planner, nav.fallback):
        if planner is None:
            continue
        if planner is nav.fallback:
            log.event("fallback", t, planner=planner.name)
        try:
            plan = planner.plan(seen.pose, t, seen.scene)
        except PlanningFailure as exc:
            log.event(
                "plan_failure", t, planner=planner.name, error=type(exc).__name__, message=str(exc)
            )
            continue
        if planner is nav.fallback:
            if nav.planner is not None and renew_fallback > 0:
                renew = t + renew_fallback * 2.0**nav.fallback_streak  # back off: no thrash
                if plan.renew_at is None or renew < plan.renew_at:
                    plan = replace(plan, renew_at=renew)
            nav.fallback_streak += 1
        else:
            nav.fallback_streak = 0
        log.event(
            "plan",
            t,
            planner=plan.planner,
            reason=reason,
            wall_time_s=plan.wall_time_s,
            steps=plan.steps,
            **{k: v for k, v in plan.info.items() if np.ndim(v) == 0},  # arrays stay in memory
            path=plan.states[:, :2],  # [m] the planned positions (viewers draw the plan)
        )
        return plan
    return None


def _brake(nav: Navigator, state: PlantState, limit: float) -> PlantState:
    """Brake (section 5.1); a dynamic plant coasts, so hold it until stopped (simulated time)."""
    state = nav.plant.step(np.zeros(2), brake=True)
    while (
        not state.collided
        and np.abs(state.velocity).max() > STOPPED_SPEED
        and state.t < limit - 1e-9
    ):
        state = nav.plant.step(np.zeros(2), brake=True)
    return state


def _hold(nav: Navigator, seen: Perception, state: PlantState, log: EventLog) -> PlantState:
    """One control period without a plan: the tracker on a plan that stays at the pose (a
    tracker that sees a moving obstacle coming moves out of its way), braking if it says so."""
    u, brake = hold_command(nav, seen, state.t, log)
    return nav.plant.step(u, brake=brake)


def hold_command(
    nav: Navigator, seen: Perception, t: float, log: EventLog
) -> tuple[np.ndarray, bool]:
    """(command, brake) of `_hold`."""
    pose = np.asarray(seen.pose, dtype=float)
    hold = Plan(
        np.array([t, t + HOLD_S]), np.vstack([pose, pose]), np.zeros((1, 2)),
        np.vstack([seen.y, seen.y]), "hold", 0.0,
    )  # fmt: skip
    nav.tracker.reset(hold)
    control = nav.tracker.track(seen.pose, t, hold)
    for ev in control.events:
        log.event(ev.get("event", "tracker"), t, **{k: v for k, v in ev.items() if k != "event"})
    # a tracker that only holds asks for (about) nothing: then brake, as without a tracker
    moving = not control.brake and bool(np.any(np.abs(control.u) > HOLD_STILL))
    return (control.u if moving else np.zeros(2)), not moving


def _sense(nav: Navigator, state: PlantState, log: EventLog) -> Perception | None:
    """Sensor + Location of Algorithm 1; None when the localiser gave up (logged)."""
    for ev in state.events:  # the plant's own (serial link: faults, stale)
        log.event(ev["event"], state.t, **{k: v for k, v in ev.items() if k != "event"})
    try:
        return nav.sensing.sense(state)
    except LocalizationLost as exc:
        log.event("localization_lost", state.t, message=str(exc))
        return None


def why_replan(
    cfg: Config, control: Control, plan: Plan, seen: Perception, delta: float, t: float
) -> str | None:
    """Why the inner loop ends after this step (eqs. 17-19), or None to keep tracking."""
    if control.replan:
        return "tracker"
    if delta >= cfg.loop.delta_bound:
        return "delta"
    if blocked_ahead(
        plan, seen, t, cfg.loop.check_ahead, cfg.robot.radius, cfg.loop.check_predicted
    ):
        return "blocked"
    if t >= plan.t_end - 1e-9:
        return "plan_end"
    if plan.renew_at is not None and t >= plan.renew_at - 1e-9:
        return "renew"  # the moving horizon: a plan toward a sub-goal, renewed before it
    return None


def _remember(
    ep: Episode,
    log: EventLog,
    k: int,
    state: PlantState,
    seen: Perception,
    plan: Plan,
    control: Control,
    delta: float,
    control_ms: float,
) -> None:
    """Keep one step in memory and write it to the run record."""
    ref = plan.state_at(state.t)  # the planned state at the time the pose is reached
    ep.times.append(state.t)
    ep.poses.append(state.pose)
    ep.estimates.append(seen.pose)
    ep.references.append(ref)
    ep.velocities.append(state.velocity)
    ep.control_ms.append(control_ms)
    ep.deltas.append(delta)
    ep.tracker_info.append(control.info)
    if log.record is None:  # (no record: the step's line is not made)
        return
    log.step(
        {
            "k": k,
            "t": state.t,
            "pose": state.pose,
            "estimate": seen.pose,
            "reference": ref,
            "command": control.u,
            "velocity": state.velocity,
            "delta": delta,
            "y": seen.y,
            "plan": len(ep.plans) - 1,
            "control_ms": control_ms,
            **{f"tracker_{key}": v for key, v in control.info.items()},
            **{f"sensing_{key}": v for key, v in seen.info.items()},
            **state.record,
        }
    )


def run_episode(
    cfg: Config,
    nav: Navigator,
    record: RunRecord | None = None,
    on_step: Callable[[float], None] | None = None,
) -> Episode:
    """Run Algorithm 1 once; returns the in-memory episode (the record is written as it goes).

    The outcome is an `Outcome`: reached, collided, timeout, plan_failed or lost.
    """
    loop, limit = cfg.loop, cfg.scenario.time_limit
    _warm_up()  # (numba's cached kernel loaded before the clock starts, as the planner's)
    watch_interrupts()  # a Ctrl-C that something swallows (building the navigator, a step)
    interrupts = interrupt_mark() if nav.interrupts is None else nav.interrupts  # stops the run
    ep, wall0 = Episode(), time.perf_counter()
    log = EventLog(ep, record)
    state = nav.plant.reset(np.asarray(cfg.world.start, dtype=float))
    seen = _sense(nav, state, log)
    plan: Plan | None = None
    reason: str | None = "start"  # why the inner (tracking) loop ended; None: it goes on
    failures, k = 0, 0
    while seen is not None:
        raise_if_interrupted_since(interrupts)
        if (reason is not None or loop.brake_on_entry) and seen.y[0] <= loop.beta:
            log.event("brake", state.t, d_g=float(seen.y[0]))  # inside beta: brake
            state = _brake(nav, state, limit)
            ep.outcome = Outcome.COLLIDED if state.collided else Outcome.REACHED
            break
        if state.t >= limit - 1e-9:
            log.event("timeout", state.t, time_limit=limit)
            ep.outcome = Outcome.TIMEOUT
            break
        if reason is not None:  # Prediction (eqs. 4-19), A* if the planner fails
            plan = make_plan(nav, seen, state.t, log, reason, loop.fallback_renew)
            if plan is None:
                failures += 1
                if failures >= loop.max_plan_failures:
                    log.event("gave_up", state.t, failures=failures)
                    ep.outcome = Outcome.PLAN_FAILED
                    break
                # never drive blind: the tracker holds the robot where it is, which the NMPC
                # does out of a moving obstacle's way (its evasive rung), else brakes
                state = _hold(nav, seen, state, log)
                seen = _sense(nav, state, log)
                if state.collided:  # a moving obstacle can still run into a stopped robot
                    ep.outcome = Outcome.COLLIDED
                    break
                continue
            failures, reason = 0, None
            ep.plans.append(plan)
            nav.tracker.reset(plan)
        tic = time.perf_counter()  # Tracking (eqs. 20-33)
        control = nav.tracker.track(seen.pose, state.t, plan)
        control_ms = 1e3 * (time.perf_counter() - tic)
        for ev in control.events:
            log.event(
                ev.get("event", "tracker"),
                state.t,
                **{key: v for key, v in ev.items() if key != "event"},
            )
        state = nav.plant.step(control.u, brake=control.brake)
        seen = _sense(nav, state, log)  # Sensor, Location
        if seen is None:
            break
        delta = deviation(plan, seen, state.t, loop)  # update Delta (eq. 18)
        _remember(ep, log, k, state, seen, plan, control, delta, control_ms)
        k += 1
        if on_step:
            on_step(state.t)
        if state.collided:
            ep.outcome = Outcome.COLLIDED
            break
        reason = why_replan(cfg, control, plan, seen, delta, state.t)
        if reason is not None:
            log.event("replan", state.t, reason=reason, delta=delta)
    if seen is None:
        ep.outcome = Outcome.LOST
    if ep.outcome == Outcome.COLLIDED:
        log.event("collision", state.t, pose=state.pose)
    ep.final_pose, ep.final_t = state.pose, state.t
    ep.final_speed = float(np.abs(state.velocity).max())
    ep.wall_time_s = time.perf_counter() - wall0
    ep.link = nav.plant.link_summary()  # the serial link: both ends' timing, counters
    if ep.link:
        log.event("link_summary", state.t, **ep.link)
    return ep
