"""`NavigateEnv`: a mjnav scenario, plant, sensing and disturbance as a Gymnasium environment.

Spaces (float32):

* observation, a ``Dict``: ``y`` = eq. 53's measurement [d_g (m), theta_g (rad), d_o (m),
  theta_o (rad)] as mjnav's sensing gives it (truth, or LIDAR + particle filter), bearings in
  the robot's frame; ``beams`` = the ranges [m] of ``sensing.lidar.beams`` beams spread over
  ``sensing.lidar.fov`` around the heading, ``max_range`` where nothing returns: the simulated
  LIDAR's last scan with ``sensing = "lidar"``, exact ranges (sphere tracing on the world's
  signed distance at the true pose) with ``sensing = "truth"``.
* action: the body-velocity command [v (m/s), omega (rad/s)] within the robot's limits
  (``robot.v_max``, ``robot.omega_max``; v >= 0 unless ``tracker.nmpc.allow_reverse``); the
  plant applies its wheel limits on top, as in `mjnav run`.

Reward per step: the progress toward the target (the true distance's decrease [m]), minus
``TIME_COST`` per step, plus ``ARRIVAL_REWARD`` on arrival and minus ``COLLISION_COST`` on a
collision. Termination: arrival (the true distance within ``loop.beta``, the brake radius of
Table 1), a collision, or the localiser giving up (``info["outcome"]`` says which);
truncation at ``scenario.time_limit``.

Seeding: ``reset(seed=s)`` runs mjnav's own streams from seed s (`mjnav.build.component_rngs`),
the draws of `mjnav run --seed s`; without a seed one is drawn from the environment's
generator. ``render_mode = "rgb_array"`` renders the scenario's MuJoCo world off-screen from its
top camera, the robot at its true pose (either plant).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from mjnav.build import Surroundings, build_surroundings, component_rngs
from mjnav.config import load_config
from mjnav.errors import LocalizationLost
from mjnav.sensing.lidar import beam_angles
from mjnav.types import PlantState, wrap_angle
from mjnav.world import World

TIME_COST = 0.01  # [-] per step
ARRIVAL_REWARD = 10.0
COLLISION_COST = 10.0
TRACE_STEPS = 200  # sphere-tracing iterations of an exact beam (most end in a few)
TRACE_EPS = 1e-5  # [m] a beam this close to a surface has hit it


class NavigateEnv(gymnasium.Env):
    """``mjnav/Navigate-v0``; see the module docstring for the spaces and the reward."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str = "paper-static",
        plant: str = "kinematic",
        sensing: str = "truth",
        disturbance: str = "none",
        overrides: tuple[str, ...] | list[str] = (),
        render_mode: str | None = None,
        size: tuple[int, int] = (320, 240),
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode = {render_mode!r}: allowed None or 'rgb_array'")
        self.cfg = load_config(
            scenario,
            [
                f'plant.kind="{plant}"',
                f'sensing.kind="{sensing}"',
                f'disturbance.model="{disturbance}"',
                *overrides,
            ],
        )
        self.render_mode, self.size = render_mode, size
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.cfg.loop.control_period)}
        r, lidar = self.cfg.robot, self.cfg.sensing.lidar
        v_lo = -r.v_max if self.cfg.tracker.nmpc.allow_reverse else 0.0
        self.action_space = spaces.Box(
            np.array([v_lo, -r.omega_max], np.float32),
            np.array([r.v_max, r.omega_max], np.float32),
            dtype=np.float32,
        )
        pi = np.float32(math.pi)
        self.observation_space = spaces.Dict(
            {
                "y": spaces.Box(
                    np.array([0.0, -pi, 0.0, -pi], np.float32),
                    np.array([np.inf, pi, np.inf, pi], np.float32),
                    dtype=np.float32,
                ),
                "beams": spaces.Box(0.0, np.float32(lidar.max_range), (lidar.beams,), np.float32),
            }
        )
        self._angles = beam_angles(lidar)  # the simulated LIDAR's beams
        self.world = World(self.cfg.world)
        self.nav: Surroundings | None = None  # plant, sensing: rebuilt by every reset
        self.state: PlantState | None = None
        self.seen = None
        self.mjnav_seed: int | None = None
        self._renderer = None

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.mjnav_seed = int(seed) if seed is not None else int(self.np_random.integers(2**32))
        self._close_plant()
        self.nav = build_surroundings(self.cfg, component_rngs(self.mjnav_seed))
        self.state = self.nav.plant.reset(np.asarray(self.cfg.world.start, dtype=float))
        self.seen = self.nav.sensing.sense(self.state)
        self._distance = self._target_distance()
        return self._observation(), self._info("running")

    def step(self, action):
        if self.nav is None or self.state is None:
            raise RuntimeError("call reset() before step()")
        u = np.clip(np.asarray(action, dtype=float).reshape(2), self.action_space.low,
                    self.action_space.high)  # fmt: skip
        self.state = self.nav.plant.step(u)
        outcome = "running"
        try:
            self.seen = self.nav.sensing.sense(self.state)
        except LocalizationLost:
            outcome = "lost"
        d = self._target_distance()
        reward = (self._distance - d) - TIME_COST
        self._distance = d
        if self.state.collided:
            outcome, reward = "collided", reward - COLLISION_COST
        elif outcome == "running" and d <= self.cfg.loop.beta:
            outcome, reward = "reached", reward + ARRIVAL_REWARD
        terminated = outcome != "running"
        truncated = not terminated and self.state.t >= self.cfg.scenario.time_limit - 1e-9
        if truncated:
            outcome = "timeout"
        return self._observation(), float(reward), terminated, truncated, self._info(outcome)

    def render(self):
        if self.render_mode != "rgb_array" or self.state is None:
            return None
        from mjnav.sim import mujoco
        from mjnav.sim.world_model import build_world, robot_name

        if self._renderer is None:
            wm = build_world(self.cfg, offscreen=self.size)
            data = mujoco.MjData(wm.model)
            mujoco.mj_resetDataKeyframe(wm.model, data, wm.model.key(robot_name("home")).id)
            renderer = mujoco.Renderer(wm.model, self.size[1], self.size[0])
            root = wm.model.joint(robot_name("root")).qposadr[0]
            self._renderer = (wm, data, renderer, root, float(data.qpos[root + 2]))
        wm, data, renderer, root, z0 = self._renderer
        x, y, a = self.state.pose
        data.qpos[root : root + 3] = (x, y, z0)
        data.qpos[root + 3 : root + 7] = (math.cos(a / 2), 0.0, 0.0, math.sin(a / 2))
        wm.set_mocap(data, self.state.t)
        mujoco.mj_forward(wm.model, data)
        renderer.update_scene(data, camera="top")
        return renderer.render().copy()

    def close(self) -> None:
        self._close_plant()
        if self._renderer is not None:
            self._renderer[2].close()
            self._renderer = None

    # ------------------------------------------------------------------ helpers
    def _close_plant(self) -> None:
        if self.nav is not None:
            self.nav.plant.close()
            self.nav = None

    def _target_distance(self) -> float:
        p = self.state.pose[:2]
        return float(np.hypot(*(self.world.target_position(self.state.t) - p)))

    def _observation(self) -> dict[str, np.ndarray]:
        lidar = self.cfg.sensing.lidar
        scan = getattr(self.nav.sensing, "scan", None)
        if scan is not None:  # the simulated LIDAR's last scan
            beams = np.where(scan.valid & np.isfinite(scan.ranges), scan.ranges, lidar.max_range)
        else:
            beams = self.exact_beams(self.state.pose, self.state.t)
        y = np.asarray(self.seen.y, dtype=float).copy()
        y[1], y[3] = wrap_angle(y[1]), wrap_angle(y[3])
        return {
            "y": np.clip(
                y, self.observation_space["y"].low, self.observation_space["y"].high
            ).astype(np.float32),
            "beams": np.clip(beams, 0.0, lidar.max_range).astype(np.float32),
        }

    def exact_beams(self, pose: np.ndarray, t: float) -> np.ndarray:
        """[m] the ranges of the beams from ``pose`` at time ``t``: sphere tracing (march each
        beam by the world's clearance at its tip, walls included) to ``TRACE_EPS``."""
        max_range = self.cfg.sensing.lidar.max_range
        ang = pose[2] + self._angles
        d = np.zeros(len(ang))
        ux, uy = np.cos(ang), np.sin(ang)
        times = np.full(len(ang), t)
        hit = np.zeros(len(ang), dtype=bool)
        for _ in range(TRACE_STEPS):
            live = ~hit & (d < max_range)
            if not live.any():
                break
            pts = np.column_stack([pose[0] + d[live] * ux[live], pose[1] + d[live] * uy[live]])
            c = self.world.clearance_along(pts, times[live])
            idx = np.flatnonzero(live)
            hit[idx[c <= TRACE_EPS]] = True
            d[idx] += np.maximum(c, 0.0) * (c > TRACE_EPS)
        return np.where(hit, d, max_range)

    def _info(self, outcome: str) -> dict[str, Any]:
        return {
            "t": self.state.t,
            "pose": self.state.pose.copy(),
            "estimate": None if self.seen is None else np.asarray(self.seen.pose).copy(),
            "outcome": outcome,
            "mjnav_seed": self.mjnav_seed,
        }
