"""M12: no child of a run outlives it. A serial run has three children (the vehicle emulator,
the link process and multiprocessing's resource tracker); killed by SIGKILL, SIGTERM or SIGINT
the run takes every one of them down within 2 s, and a reader of its output sees the stream
end (no child holds the parent's stdout or stderr)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from mjnav.link.timing import alive, descendants


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_killed_serial_run_leaves_no_child_behind(tmp_path, sig):
    cmd = [sys.executable, "-m", "mjnav", "run", "paper-indoor", "--plant", "serial"]
    cmd += ["--no-video", "--no-plot", "--out", str(tmp_path / "o")]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 60.0
        kids: set[int] = set()
        while time.monotonic() < deadline:  # until the emulator, tracker and link all run
            kids = descendants(proc.pid)
            if len(kids) >= 3 and (tmp_path / "o" / "seed-0" / "steps.jsonl").exists():
                break
            assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
            time.sleep(0.2)
        else:
            pytest.fail(f"the serial run did not get going in 60 s (children {kids})")
        assert len(kids) >= 3
        got: list[bytes] = []
        reader = threading.Thread(target=lambda: got.append(proc.stdout.read()), daemon=True)
        reader.start()  # read() returns at EOF: when every holder of the stream is gone
        proc.send_signal(sig)
        killed = time.monotonic()
        reader.join(10.0)
        eof = time.monotonic() - killed
        assert not reader.is_alive(), f"the output stream was still open 10 s after {sig.name}"
        out = got[0]
        proc.wait(5.0)
        time.sleep(max(0.0, 2.0 - (time.monotonic() - killed)))
        left = sorted(k for k in kids if alive(k))
        assert left == [], f"alive 2 s after {sig.name}: {left}"
        assert eof <= 2.0, f"the output stream ended {eof:.2f} s after {sig.name}"
        if sig == signal.SIGINT:
            assert proc.returncode == 130
            assert b"mjnav: interrupted; finished runs are on disk" in out
    finally:
        if proc.poll() is None:
            proc.kill()
        for k in descendants(proc.pid):
            os.kill(k, signal.SIGKILL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_descendants_and_alive_read_the_process_tree():
    """Against what the processes say of themselves: a shell's child's pid, printed."""
    shell = subprocess.Popen(
        ["sh", "-c", "sleep 30 & echo $!; wait"], stdout=subprocess.PIPE, text=True
    )
    try:
        child = int(shell.stdout.readline())
        assert descendants(shell.pid) == {child}
        assert descendants(os.getpid()) >= {shell.pid, child}
        assert alive(shell.pid) and alive(child)
        os.kill(child, signal.SIGKILL)
        shell.wait(10.0)  # the shell's wait returns: the child is gone, the shell exits
        assert not alive(child) and not alive(shell.pid)
        assert descendants(shell.pid) == set()
    finally:
        if shell.poll() is None:
            shell.kill()
