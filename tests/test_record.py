"""Run records survive a crash: a run killed with SIGKILL keeps every finished step; the
fast line writer gives the values of the json path."""

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mjnav.cli import main
from mjnav.record import MARKER, dumps_line, read_jsonl, to_jsonable


def test_sigkill_midway_keeps_every_finished_step(tmp_path):
    out = tmp_path / "out"
    # many seeds, so the process is certainly inside a run when it is killed
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mjnav",
            "run",
            "paper-indoor",
            "--seeds",
            "500",
            "--disturbance",
            "d1",
            "--no-plot",
            "--no-video",
            "--out",
            str(out),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if (out / "seed-2" / "steps.jsonl").exists() and (
                out / "seed-2" / "steps.jsonl"
            ).stat().st_size > 20000:
                break
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    runs = sorted(out.glob("seed-*"), key=lambda p: int(p.name.split("-")[1]))
    unfinished = [r for r in runs if not (r / MARKER).exists()]
    assert len(unfinished) == 1  # exactly the run that was cut short
    cut = unfinished[0]
    lines = (cut / "steps.jsonl").read_text().splitlines()
    steps = read_jsonl(cut / "steps.jsonl")
    assert len(steps) >= 10
    assert len(steps) >= len(lines) - 1  # at most a torn last line
    assert [s["k"] for s in steps] == list(range(len(steps)))
    for s in steps:
        assert len(s["pose"]) == 3 and len(s["y"]) == 4 and len(s["command"]) == 2
    # the finished runs are complete and their summary lists them
    finished = [r for r in runs if (r / MARKER).exists()]
    assert len(finished) >= 2
    summary = json.loads((out / "summary.json").read_text())
    assert [r["seed"] for r in summary["runs"]] == [int(r.name[5:]) for r in finished]
    for r in finished:
        result = json.loads((r / "result.json").read_text())
        assert result["steps"] == len(read_jsonl(r / "steps.jsonl"))


def test_to_jsonable_turns_numpy_into_python_and_non_finite_floats_into_none():
    """Every kind a step's record holds, nested as it is nested there, to the exact JSON."""
    import math

    import numpy as np

    from mjnav.record import to_jsonable

    class Floaty(float):  # a float subclass goes the long way, with the same result
        pass

    step = {
        "k": 3,
        "t": 0.30000000000000004,
        "ok": True,
        "none": None,
        "name": "rfnn",
        "nan": math.nan,
        "inf": -math.inf,
        "sub": Floaty(1.5),
        "np_int": np.int64(7),
        "np_float": np.float64(2.5),
        "np_bool": np.bool_(False),
        "array": np.array([[1.0, 2.0], [3.0, 4.0]]),
        "nested": [(1, 2.0), {"a": np.float32(0.5), 4: [math.nan]}],
    }
    out = to_jsonable(step)
    assert json.dumps(out, sort_keys=True) == json.dumps(
        {
            "k": 3, "t": 0.30000000000000004, "ok": True, "none": None, "name": "rfnn",
            "nan": None, "inf": None, "sub": 1.5, "np_int": 7, "np_float": 2.5,
            "np_bool": False, "array": [[1.0, 2.0], [3.0, 4.0]],
            "nested": [[1, 2.0], {"a": 0.5, "4": [None]}],
        },
        sort_keys=True,
    )  # fmt: skip
    assert type(out["np_int"]) is int and type(out["np_float"]) is float


def _same(a, b):
    """Equal as parsed JSON, types included (1 is not 1.0), NaN equal to NaN."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float):
        return (a == b and math.copysign(1, a) == math.copysign(1, b)) or (a != a and b != b)
    return a == b


@pytest.mark.parametrize(
    "rec",
    [
        {"k": 3, "t": 0.1, "pose": np.array([1e-5, -0.0, 1e16]), "ok": True, "none": None},
        {"f32": np.array([0.1, 2.5], dtype=np.float32), "i": np.arange(3), "b": np.array([True])},
        {"s": np.float64(0.30000000000000004), "n": np.int64(-7), "u": np.uint8(250)},
        {"x": [float("nan"), float("inf"), 1.5], "tup": (1, (2.0, "a")), "nested": {"a": [{}]}},
        {"nan_array": np.array([1.0, np.nan]), "inf_scalar": np.float64(np.inf)},
        {1: "int key", "obj": np.array([None, 1.5], dtype=object)},
        {"text": "ümlaut", "big": 2**70, "c": np.complex128(1 + 2j).real},
        {"empty": np.zeros((0, 3)), "scalar0d": np.array(2.0), "grid": np.eye(2)[:, ::-1]},
        # orjson's own NumPy writer: None beside a NumPy NaN, "null" as text, a subclass
        {"none": None, "ranges": [1.5, None], "a": np.array([np.nan, 1.0]), "b": np.eye(2)},
        {"s": "null", "inf": np.array([[np.inf]]), "n": np.float64(np.nan), "x": [None]},
        {"masked": np.ma.masked_array(np.array([0.1, 2.0], dtype=np.float32)), "t": (None,)},
        {"f16": [np.float16(0.1)], "deep": {"f32": (np.float32(0.3),)}, "none": None},
    ],
)
def test_record_line_parses_to_the_values_of_the_json_path(rec):
    fast = dumps_line(rec)
    assert _same(json.loads(fast), json.loads(json.dumps(to_jsonable(rec))))


def test_record_lines_of_a_run_parse_to_the_json_paths_values(monkeypatch, tmp_path):
    import mjnav.record as record

    lines = []

    def both(rec):
        lines.append((record.json.dumps(to_jsonable(rec)), dumps_line(rec)))
        return lines[-1][1]

    monkeypatch.setattr(record, "dumps_line", both)
    main(["run", "paper-static", "--plant", "mujoco", "--sensing", "lidar", "--no-video",
          "--no-plot", "--set", "scenario.time_limit=3.0", "--out", str(tmp_path)])  # fmt: skip
    assert len(lines) > 30
    for ref, fast in lines:
        assert _same(json.loads(fast), json.loads(ref))
