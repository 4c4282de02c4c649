"""M12: a property test of every input path of ``mjnav run``. Valid scenario files and
``--set`` values are mutated (wrong types, NaN and inf, huge, tiny and negative numbers, missing
and extra keys, tables replaced by scalars, bytes that are not UTF-8, arbitrary ``--set`` text)
and each must end in exactly one of two ways: exit 0 with a complete run record, or exit 2 with
one line on stderr. Anything else (a traceback, another exit code, a half-written record) fails.

The runs are kept short so that hundreds of examples fit in CI: the navigator is A* + PID on
the kinematic plant and the simulated time at most 2 s (flags and a last ``--set`` that the
mutations come before). ``MJNAV_FUZZ_EXAMPLES`` sets the example count (default 500);
hypothesis is derandomised, so CI runs the same examples every time (``MJNAV_FUZZ_RANDOM=1``
draws new ones, to look for more).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import tomllib
import typing
from pathlib import Path

from helpers import TINY
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from mjnav.cli import main
from mjnav.config import Config

EXAMPLES = int(os.environ.get("MJNAV_FUZZ_EXAMPLES", "500"))
PINNED = [
    "--plant", "kinematic", "--planner", "astar", "--tracker", "pid", "--sensing", "truth",
    "--disturbance", "d1", "--no-video", "--no-plot",
]  # fmt: skip


def _leaf_paths(cls: type, prefix: str = "") -> list[str]:
    """Every key path of the schema (tables descended into)."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(hints[f.name]):
            out += _leaf_paths(hints[f.name], key + ".")
        else:
            out.append(key)
    return out


def _numeric_leaves(cls: type, prefix: str = "") -> list[tuple[str, float, float, bool]]:
    """(key path, low, high, integer) of every number of the schema, its allowed range cut to
    +-100 (a value a user might try that loads, so the run itself meets it)."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp, key = hints[f.name], f"{prefix}{f.name}"
        if typing.get_args(tp) in ((int, type(None)), (float, type(None))):  # unset or a number
            tp = typing.get_args(tp)[0]
        if dataclasses.is_dataclass(tp):
            out += _numeric_leaves(tp, key + ".")
        elif tp in (int, float):
            m = f.metadata
            low = max(m.get("ge", m.get("gt", -100.0)), -100.0)
            high = min(m.get("le", m.get("lt", 100.0)), 100.0)
            out.append((key, float(low), float(high), tp is int))
    return out


NUMERIC = _numeric_leaves(Config)
LEAVES = [
    *_leaf_paths(Config),
    "world.obstacles[0].radius",
    "world.obstacles[0].center",
    "world.obstacles[0].shape",
    "world.obstacles[0].size",
    "world.obstacles[0].path",
    "world.target.position",
]
BASE = tomllib.loads(TINY)

numbers = st.one_of(
    st.floats(0.01, 10.0),  # often a valid value: the run goes on
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1, 0.0, -0.0, 1e-300, 1e300, -1e300, 2**63, -(2**64), 10**400]),
)
scalars = st.one_of(numbers, st.booleans(), st.text(max_size=8))
values = st.one_of(
    scalars,
    st.lists(numbers, max_size=5),
    st.lists(st.lists(numbers, max_size=3), max_size=3),
    st.dictionaries(st.sampled_from(["x", "radius", "position", "kind"]), scalars, max_size=2),
)


def _toml_value(v: typing.Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def _dump(raw: dict[str, typing.Any]) -> str:
    """TOML text of a nested dict: top-level tables as [sections], deeper ones inline."""
    lines = []
    for section, table in raw.items():
        if not isinstance(table, dict):
            lines.append(f"{json.dumps(section)} = {_toml_value(table)}")
    for section, table in raw.items():
        if isinstance(table, dict):
            lines.append(f"[{json.dumps(section)}]")
            lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _parts(path: str) -> list[str | int]:
    out: list[str | int] = []
    for part in path.split("."):
        if part.endswith("]"):
            name, index = part[:-1].split("[")
            out += [name, int(index)]
        else:
            out.append(part)
    return out


def _set(raw: dict, path: str, value: typing.Any) -> None:
    parts = _parts(path)
    node: typing.Any = raw
    for p in parts[:-1]:
        if isinstance(p, int):
            if not isinstance(node, list) or len(node) <= p:
                return
            node = node[p]
        else:
            if not isinstance(node, dict):
                return
            node = node.setdefault(p, {})
    if isinstance(node, dict) and isinstance(parts[-1], str):
        node[parts[-1]] = value


def _delete(raw: dict, path: str) -> None:
    parts = _parts(path)
    node: typing.Any = raw
    for p in parts[:-1]:
        try:
            node = node[p]
        except (KeyError, IndexError, TypeError):
            return
    if isinstance(node, dict):
        node.pop(parts[-1], None)


set_op = st.tuples(st.just("set"), st.sampled_from(LEAVES), values)
extra_op = st.tuples(
    st.just("set"),
    st.builds(lambda s, k: f"{s}.{k}", st.sampled_from([*BASE, "loop", "robot"]),
              st.text("abcxyz_", min_size=1, max_size=6)),
    values,
)  # fmt: skip
delete_op = st.tuples(
    st.just("delete"),
    st.sampled_from(["world", "world.start", "world.target", "world.bounds", "scenario",
                     "world.obstacles", "world.target.position", "scenario.name"]),
    st.none(),
)  # fmt: skip
table_op = st.tuples(
    st.just("set"), st.sampled_from(["world", "scenario", "robot", "loop", "planner"]), scalars
)
in_range_op = st.sampled_from(NUMERIC).flatmap(
    lambda leaf: st.tuples(
        st.just("set"),
        st.just(leaf[0]),
        st.integers(int(leaf[1]), int(leaf[2])) if leaf[3] else st.floats(leaf[1], leaf[2]),
    )
)  # a value the schema allows: the run goes on with it, and must end in a record
file_ops = st.lists(
    st.one_of(in_range_op, in_range_op, set_op, extra_op, delete_op, table_op), max_size=3
)
set_text = st.one_of(values.map(_toml_value), st.text(max_size=12))
in_range_set = in_range_op.map(lambda op: (op[1], _toml_value(op[2])))
cli_sets = st.lists(
    st.one_of(in_range_set, in_range_set, st.tuples(st.sampled_from(LEAVES), set_text)),
    max_size=2,
)
garbage = st.one_of(
    st.none(),
    st.none(),
    st.none(),
    st.tuples(st.integers(0, 400), st.binary(min_size=1, max_size=4).map(bytes)),
)


def _check(argv: list[str], out: Path, capsys) -> None:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a malformed option
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    event(f"exit {code}")
    if code == 0:
        summary = json.loads((out / "summary.json").read_text())
        assert len(summary["runs"]) == 1
        assert (out / "seed-0" / "COMPLETE").exists()
        assert (out / "seed-0" / "result.json").exists()
        return
    assert code == 2, (code, err)
    lines = err.strip("\n").split("\n")
    if lines[0].startswith("usage:"):  # argparse's own error: usage line, then one message
        assert len(lines) == 2 and lines[1].startswith("mjnav: error: "), err
    else:
        assert len(lines) == 1 and err.startswith("mjnav: error: "), err


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize="MJNAV_FUZZ_RANDOM" not in os.environ,  # set it to explore new examples
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(ops=file_ops, sets=cli_sets, junk=garbage)
def test_every_mutated_input_ends_in_a_record_or_one_line(capsys, ops, sets, junk):
    raw = json.loads(json.dumps(BASE))  # a deep copy
    for op, path, value in ops:
        _set(raw, path, value) if op == "set" else _delete(raw, path)
    data = _dump(raw).encode("utf-8")
    if junk is not None:
        at, extra = junk
        data = data[:at] + extra + data[at:]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.toml"
        path.write_bytes(data)
        out = Path(tmp) / "out"
        argv = ["run", str(path), "--out", str(out), *PINNED]
        for key, text in sets:
            argv += ["--set", f"{key}={text}"]
        argv += ["--set", "scenario.time_limit=2.0"]
        _check(argv, out, capsys)
