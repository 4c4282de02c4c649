import os
import signal

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

# A shell without job control starts a background command (`pytest ... &` in a script) with
# SIGINT ignored, and every process started from it inherits that: the tests of Ctrl-C
# (tests/test_interrupts.py, tests/test_children.py) would send SIGINT to runs that ignore it,
# as mjnav rightly does when its caller asked for that. The suite tests Ctrl-C, so it gives
# SIGINT Python's usual handler; a handler resets to the default at exec, for every child.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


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


def pytest_collection_modifyitems(config, items):
    """``realtime`` tests measure the machine as much as the code: they run only when asked
    for by name (``pytest -m realtime``), never in the default or the quick (-m "not slow")
    suite, so the README's test command passes on a busy machine."""
    if "realtime" in (config.getoption("markexpr") or ""):
        return
    keep = [item for item in items if item.get_closest_marker("realtime") is None]
    if len(keep) < len(items):
        config.hook.pytest_deselected(items=[i for i in items if i not in keep])
        items[:] = keep
