"""Where the MJCF models are: ``models/`` at the top of the repository, shipped as package data.

``mjnav/sim/models`` is a symbolic link to the repository's ``models/`` directory, so the files
have one home (``models/diffbot/``) and ``pip install .`` copies them into the wheel as package
data of ``mjnav.sim`` (``pyproject.toml``, ``[tool.setuptools.package-data]``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def model_path(*parts: str) -> Path:
    """Path of a shipped model file, e.g. ``model_path("diffbot", "diffbot.xml")``."""
    path = Path(str(resources.files("mjnav.sim").joinpath("models", *parts)))
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: model file missing from the mjnav installation "
            "(reinstall mjnav; the models are package data of mjnav.sim)"
        )
    return path
