"""Ctrl-C a serial run at a random moment of its start, numba's cache cold each time, and say how
each run ended. `tests/test_children.py` makes one such try with the cache as it finds it; a
Ctrl-C in the middle of a cold numba compile could be lost in a finaliser, turn into numba's
own RuntimeError, or crash the interpreter's exit (CHANGELOG, M11). This probe is how those
were counted, before and after the fix.

    python experiments/probe_interrupts.py --tries 20 --seed 0

Each try empties numba's cache of the imported mjnav (the ``*.nbi``/``*.nbc`` files beside
its kernels: the next run compiles them again), starts
``mjnav run paper-indoor --plant serial``, waits until the run has written its record's first
file and a drawn delay more, sends SIGINT to the run (not its children), and records: the
time until its output stream ended, the exit code, and which of its children were alive 2 s
after. A try is good when the stream ended within 2 s, the exit code is 130 and no child is
left: what `tests/test_children.py` asks.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

import mjnav
from mjnav.link.timing import alive, descendants


def empty_numba_cache() -> int:
    files = [f for f in Path(mjnav.__file__).parent.rglob("*") if f.suffix in (".nbi", ".nbc")]
    for f in files:
        f.unlink(missing_ok=True)
    return len(files)


def one_try(delay: float, out: Path) -> dict[str, object]:
    cmd = [sys.executable, "-m", "mjnav", "run", "paper-indoor", "--plant", "serial"]
    cmd += ["--no-video", "--no-plot", "--out", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env)
    try:
        end = time.monotonic() + 120.0
        while not (out / "seed-0" / "steps.jsonl").exists():
            if proc.poll() is not None or time.monotonic() > end:
                return {"delay": delay, "result": f"did not start (exit {proc.poll()})"}
            time.sleep(0.1)
        time.sleep(delay)
        kids = descendants(proc.pid)
        got: list[bytes] = []
        reader = threading.Thread(target=lambda: got.append(proc.stdout.read()), daemon=True)
        reader.start()
        proc.send_signal(signal.SIGINT)
        sent = time.monotonic()
        reader.join(12.0)
        eof = time.monotonic() - sent if not reader.is_alive() else None
        if eof is None:
            proc.kill()
            reader.join(5.0)
        code = proc.wait(10.0)
        time.sleep(max(0.0, 2.0 - (time.monotonic() - sent)))
        left = sorted(k for k in kids if alive(k))
        good = eof is not None and eof <= 2.0 and code == 130 and not left
        text = got[0].decode(errors="replace") if got else ""
        return {
            "delay": delay,
            "eof": eof,
            "code": code,
            "children": len(kids),
            "left": left,
            "result": "good" if good else "BAD",
            "tail": "" if good else text[-3000:],
        }
    finally:
        if proc.poll() is None:
            proc.kill()
        for k in descendants(proc.pid):
            os.kill(k, signal.SIGKILL)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tries", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0, help="seed of the delays")
    ap.add_argument(
        "--max-delay",
        type=float,
        default=14.0,
        help="s after the record's first file; the cold compile runs in it",
    )
    ap.add_argument("--warm", action="store_true", help="keep numba's cache")
    args = ap.parse_args()
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:  # started by `&` without job control:
        signal.signal(signal.SIGINT, signal.default_int_handler)  # the runs would inherit it
    rng = np.random.default_rng(args.seed)
    bad = 0
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.tries):
            if not args.warm:
                empty_numba_cache()
            r = one_try(float(rng.uniform(0.5, args.max_delay)), Path(tmp) / f"try-{i}")
            eof = "open" if r.get("eof") is None else f"{r['eof']:.2f} s"
            print(
                f"try {i:2d}: SIGINT {r['delay']:5.1f} s in; stream ended {eof}, "
                f"exit {r.get('code')}, children {r.get('children')}, left {r.get('left')}: "
                f"{r['result']}",
                flush=True,
            )
            if r["result"] != "good":
                bad += 1
                print(r.get("tail", ""), flush=True)
    print(f"{args.tries - bad} of {args.tries} tries good")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
