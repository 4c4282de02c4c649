"""The run record: one directory per run, written as the run goes.

Layout of ``<out>/seed-<S>/``:
  config.json   the resolved configuration
  meta.json     versions (mjnav, mujoco, casadi, numpy, Python), seed, start time, command
  steps.jsonl   one JSON object per control step, line-flushed (a killed run keeps them);
                with LIDAR sensing a fresh scan's thinned ranges and particles too
                (sensing_scan, sensing_particle_poses), with the NMPC its horizon
  events.jsonl  plan, replan, brake, collision, fallback, plan_failure, timeout, ...
  result.json   the run's metrics, written at the end
  COMPLETE      marker written last: its absence means the run did not finish
  run.mcap      with --mcap: the same steps and events as Foxglove messages
                (`mjnav.study.foxglove`; `mjnav export` writes it from the record)
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import platform
import sys
import time
from pathlib import Path
from typing import IO, Any

import numpy as np

import mjnav

try:  # the step and event lines' writer (a dependency; the standard library's json without it)
    import orjson
except ImportError:  # pragma: no cover - installed with mjnav
    orjson = None
from mjnav.config import Config, config_to_dict

MARKER = "COMPLETE"


def to_jsonable(x: Any) -> Any:
    """``x`` with NumPy values as Python ones and non-finite Python floats as None (a step's
    record is mostly plain floats: they are told apart first, by exact type)."""
    t = type(x)
    if t is float:
        return x if math.isfinite(x) else None
    if t is int or t is str or t is bool or x is None:
        return x
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_jsonable(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


class _NotFast(Exception):
    """A value the fast line writer leaves to `to_jsonable` and json (see `dumps_line`)."""


def _fast_default(x: Any) -> Any:
    """orjson's hook for what it does not write itself: NumPy arrays and scalars of bool,
    int and float, as `to_jsonable` turns them into Python values; a non-finite float among
    them (json writes NaN or Infinity there, orjson would write null) and anything else go
    back to the json path."""
    if type(x) is np.ndarray and x.ndim == 1 and x.dtype == np.float64:  # most of a record
        v = x.tolist()
        if not all(map(math.isfinite, v)):
            raise _NotFast
        return v
    if isinstance(x, np.ndarray | np.generic) and x.dtype.itemsize <= 8:
        kind = x.dtype.kind
        if kind == "f":
            if not np.isfinite(x).all():
                raise _NotFast
            return x.tolist() if isinstance(x, np.ndarray) else x.item()
        if kind in "biu":
            return x.tolist() if isinstance(x, np.ndarray) else x.item()
    raise _NotFast


_FAST_OPTIONS = orjson.OPT_PASSTHROUGH_DATACLASS | orjson.OPT_PASSTHROUGH_DATETIME if orjson else 0
# orjson writing NumPy's float64, integer and bool arrays and scalars itself (no `default`
# call per array): the json path's values wherever they are finite
_NUMPY_OPTIONS = _FAST_OPTIONS | orjson.OPT_SERIALIZE_NUMPY if orjson else 0
_WIDE = frozenset(
    np.dtype(t)
    for t in (np.float64, np.bool_, np.int8, np.int16, np.int32, np.int64,
              np.uint8, np.uint16, np.uint32, np.uint64)
)  # fmt: skip
_PLAIN = frozenset({float, int, str, bool, type(None)})


def _numpy_nulls(x: dict | list | tuple) -> int:
    """How many nulls the json path writes for ``x`` (a record's dict, or a list or tuple in
    it) as Python's None, when orjson's own NumPy writer gives every NumPy value in it the
    json path's value; -1 when one has a dtype it writes otherwise: a float32 or float16 at
    its own precision (not as the float64 it is), a datetime as text, ... Only the dtypes of
    `_WIDE` pass. A non-finite value (NumPy's: null there, NaN in json; Python's: null in
    both) is not counted: a text with more nulls than this goes the per-value path."""
    nulls = 0
    for v in x.values() if type(x) is dict else x:
        t = type(v)
        if t is float or t is int or t is bool or t is str:  # (most of a record)
            continue
        if v is None:
            nulls += 1
        elif t is np.ndarray:
            if v.dtype not in _WIDE:
                return -1
        elif t is list or t is tuple or t is dict:
            if t is not dict and _PLAIN.issuperset(map(type, v)):
                nulls += v.count(None)  # (Python's scalars alone: compared at C speed)
                continue
            inner = _numpy_nulls(v)
            if inner < 0:
                return -1
            nulls += inner
        elif isinstance(v, np.generic | np.ndarray) and v.dtype not in _WIDE:
            return -1  # (a NumPy scalar, or an array of a subclass)
    return nulls


def dumps_line(rec: Any) -> str:
    """``json.dumps(to_jsonable(rec))`` as values: every key and value the same once parsed
    (the text is orjson's compact form). orjson writes Python's non-finite floats as null,
    as `to_jsonable` makes them; it refuses what it cannot write as json would (keys that
    are not plain str, floats other than Python's and NumPy's, ints past 64 bits, dataclasses
    ...) and such a record, one with a non-finite NumPy value, or one with text outside ASCII
    (json escapes it) is written by the json path instead.

    A record whose NumPy values all have `_WIDE` dtypes is first written by orjson's own
    NumPy writer, and kept when its text has no null but the record's Nones
    (`_numpy_nulls`): one more (a non-finite float, perhaps a NumPy NaN, which json writes
    as NaN; or "null" in a text) sends the record on to the per-value path below.
    """
    if orjson is not None:
        nulls = _numpy_nulls(rec) if type(rec) is dict else -1
        if nulls >= 0:
            try:
                out = orjson.dumps(rec, default=_fast_default, option=_NUMPY_OPTIONS)
            except (orjson.JSONEncodeError, _NotFast):
                pass
            else:
                if out.count(b"null") == nulls and out.isascii():
                    return out.decode("ascii")
        try:
            out = orjson.dumps(rec, default=_fast_default, option=_FAST_OPTIONS)
        except (orjson.JSONEncodeError, _NotFast):
            pass
        else:
            if out.isascii():
                return out.decode("ascii")
    return json.dumps(to_jsonable(rec))


def versions() -> dict[str, str]:
    out = {"mjnav": mjnav.__version__, "python": platform.python_version(), "numpy": np.__version__}
    for name in ("mujoco", "casadi"):
        # from the installed metadata: importing mujoco here would fix its GL backend before
        # mjnav.sim sets MUJOCO_GL (and costs a second for nothing)
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:  # pragma: no cover - dependencies
            out[name] = "not installed"
    return out


def write_json(path: Path, data: Any) -> None:
    """Write JSON atomically (a reader never sees half a file)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(to_jsonable(data), indent=2) + "\n")
    tmp.replace(path)


class RunRecord:
    """Writes one run's directory; every line is flushed to the OS as soon as it is written."""

    def __init__(self, directory: Path, cfg: Config, seed: int) -> None:
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        write_json(self.dir / "config.json", config_to_dict(cfg))
        write_json(
            self.dir / "meta.json",
            {
                "versions": versions(),
                "seed": seed,
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "argv": sys.argv,
                "platform": platform.platform(),
            },
        )
        self._steps: IO[str] = open(self.dir / "steps.jsonl", "w", buffering=1)  # noqa: SIM115
        self._events: IO[str] = open(self.dir / "events.jsonl", "w", buffering=1)  # noqa: SIM115
        self.sinks: list[Any] = []  # viewers fed the same dicts (mjnav.study.foxglove)

    def attach(self, sink: Any) -> None:
        """Feed ``sink.step(rec)`` / ``sink.event(rec)`` every record as it is written (the
        JSON form: what `mjnav export` reads back gives the same)."""
        self.sinks.append(sink)

    def _feed(self, verb: str, rec: dict[str, Any]) -> None:
        for sink in list(self.sinks):
            try:
                getattr(sink, verb)(rec)
            except Exception as exc:  # a viewer must not end a run: logged, then dropped
                print(f"mjnav: {type(sink).__name__} failed ({exc}); not fed again",
                      file=sys.stderr)  # fmt: skip
                self.sinks.remove(sink)

    def step(self, rec: dict[str, Any]) -> None:
        self._write(self._steps, "step", rec)

    def event(self, rec: dict[str, Any]) -> None:
        self._write(self._events, "event", rec)

    def _write(self, f: IO[str], verb: str, rec: dict[str, Any]) -> None:
        if not self.sinks:  # the line alone: `dumps_line` (the same values)
            f.write(dumps_line(rec) + "\n")
            return
        rec = to_jsonable(rec)
        f.write(json.dumps(rec) + "\n")
        self._feed(verb, rec)

    def finish(self, result: dict[str, Any]) -> None:
        self.close()
        write_json(self.dir / "result.json", result)
        (self.dir / MARKER).write_text("ok\n")

    def close(self) -> None:
        for f in (self._steps, self._events):
            if not f.closed:
                f.close()
        for sink in self.sinks:
            if hasattr(sink, "close"):
                sink.close()
        self.sinks = []


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """Read a JSON Lines file, ignoring a last line cut short by a crash."""
    out = []
    lines = Path(path).read_text().splitlines()
    for k, line in enumerate(lines):
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            if k != len(lines) - 1:
                raise
    return out
