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

from mjnav.errors import UserError

# what mujoco.rendering accepts on Linux (it raises a RuntimeError at import for anything else)
GL_BACKENDS = ("egl", "osmesa", "glfw", "glx", "disable", "disabled", "off", "false", "0")
_gl = os.environ.setdefault("MUJOCO_GL", "egl")
if _gl.lower().strip() not in (*GL_BACKENDS, "enable", "enabled", "on", "true", "1", ""):
    raise UserError(
        f"environment variable MUJOCO_GL = {_gl!r}: allowed: egl (mjnav's default when unset), "
        "osmesa, glfw, glx, or disable"
    )

import mujoco  # noqa: E402  (after MUJOCO_GL on purpose)

from mjnav.sim.assets import model_path  # noqa: E402

__all__ = ["model_path", "mujoco"]
