"""mjnav's worlds as a Gymnasium environment (``pip install mjnav[gym]``).

``import mjnav.gym`` registers ``mjnav/Navigate-v0``::

    import gymnasium, mjnav.gym
    env = gymnasium.make("mjnav/Navigate-v0", scenario="paper-static", plant="kinematic")
    policy = mjnav.gym.PaperPolicy(env)

`mjnav.gym.env` documents the spaces, the reward and the ends of an episode.
"""

from __future__ import annotations

import gymnasium

from mjnav.gym.env import NavigateEnv
from mjnav.gym.policy import PaperPolicy

ENV_ID = "mjnav/Navigate-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="mjnav.gym.env:NavigateEnv")

__all__ = ["ENV_ID", "NavigateEnv", "PaperPolicy"]
