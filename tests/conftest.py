import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def write_toml(tmp_path):
    """Write a TOML scenario file and return its path."""

    def _write(text: str, name: str = "scenario.toml"):
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write


# a bug in mjnav raises in the tests instead of ending in a logged safe stop (mjnav.errors.strict)
os.environ.setdefault("MJNAV_STRICT", "1")
