"""MuJoCo side of mjnav: worlds built from scenarios (MjSpec) and the diffbot model (the
video of a run is `mjnav.study.video`).

Importing this package sets ``MUJOCO_GL=egl`` when the user has not set it, then imports
``mujoco`` (the variable is read once, at ``import mujoco``): EGL renders off-screen without a
display, through Mesa's software EGL when there is no GPU. Modules outside this package take
MuJoCo from here (``from mjnav.sim import mujoco``) so that the variable is always set first;
modules inside it may ``import mujoco`` directly (a package's ``__init__`` runs first).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # after MUJOCO_GL on purpose

from mjnav.sim.assets import model_path

__all__ = ["model_path", "mujoco"]
