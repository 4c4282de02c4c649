"""PID tracker with a distance loop and a heading loop, in the manner of the paper's ref. [35].

Distance loop: the along-track error to the reference of the current time, expressed in the
body frame, corrects the plan's speed. Heading loop: the heading error to a carrot point
``lookahead`` seconds ahead on the plan. Both loops clamp their integrators and stop
integrating while the output saturates (conditional integration: anti-windup).
"""

from __future__ import annotations

import numpy as np

from mjnav.config import PIDConfig, RobotConfig
from mjnav.types import Control, Plan, wrap_angle


class PIDTracker:
    name = "pid"

    def __init__(self, cfg: PIDConfig, robot: RobotConfig, dt: float) -> None:
        self.cfg = cfg
        self.robot = robot
        self.dt = dt
        self._i = np.zeros(2)
        self._prev: np.ndarray | None = None

    def reset(self, plan: Plan) -> None:
        self._i = np.zeros(2)
        self._prev = None

    def track(self, pose: np.ndarray, t: float, plan: Plan) -> Control:
        c = self.cfg
        z = plan.state_at(t)
        v_ref = float(plan.command_at(t)[0])
        th = pose[2]
        d = z[:2] - pose[:2]
        e_along = float(np.cos(th) * d[0] + np.sin(th) * d[1])
        carrot = plan.state_at(t + c.lookahead)
        to_carrot = carrot[:2] - pose[:2]
        if np.hypot(*to_carrot) > 0.05:
            heading = float(np.arctan2(to_carrot[1], to_carrot[0]))
        else:  # on top of the carrot: hold the plan's heading
            heading = float(carrot[2])
        e_head = float(wrap_angle(heading - th))
        err = np.array([e_along, e_head])
        de = np.zeros(2) if self._prev is None else (err - self._prev) / self.dt
        de[1] = 0.0 if self._prev is None else wrap_angle(err[1] - self._prev[1]) / self.dt
        self._prev = err

        v_raw = v_ref + c.kp_dist * e_along + c.ki_dist * self._i[0] + c.kd_dist * de[0]
        w_raw = c.kp_heading * e_head + c.ki_heading * self._i[1] + c.kd_heading * de[1]
        # slow down while the heading is far off, so the robot turns before it drives
        v_raw *= max(float(np.cos(e_head)), 0.0)
        v = float(np.clip(v_raw, 0.0, self.robot.v_max))
        w = float(np.clip(w_raw, -self.robot.omega_max, self.robot.omega_max))
        # anti-windup: integrate only while the loop is not saturated (or the error unwinds it)
        for k, (raw, out) in enumerate(((v_raw, v), (w_raw, w))):
            if raw == out or np.sign(err[k]) != np.sign(self._i[k]):
                self._i[k] = np.clip(
                    self._i[k] + err[k] * self.dt, -c.integral_limit, c.integral_limit
                )
        return Control(np.array([v, w]), {"e_along": e_along, "e_heading": e_head})
