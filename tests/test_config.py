"""mjnav.config: defaults, validation messages, overrides, TOML loading, round trip."""

from __future__ import annotations

import json

import pytest

from mjnav.config import (
    Config,
    ObstacleConfig,
    apply_overrides,
    builtin_scenarios,
    config_from_dict,
    config_to_dict,
    load_config,
    parse_override,
)
from mjnav.errors import ConfigError, UserError

# --------------------------------------------------------------------------- defaults


def test_defaults_load():
    cfg = config_from_dict({})
    assert cfg == Config()
    assert cfg.robot.radius == 0.25
    assert cfg.robot.half_track == 0.2
    assert cfg.loop.beta == 0.5
    assert cfg.loop.control_period == 0.1
    assert cfg.planner.kind == "rfnn"
    assert cfg.tracker.kind == "nmpc"
    assert cfg.plant.kind == "mujoco"
    assert cfg.planner.dt == 0.2
    assert cfg.planner.astar.resolution == 0.05
    assert cfg.tracker.pid.integral_limit == 0.5
    assert cfg.disturbance.model == "none"
    assert cfg.world.bounds == (-1.0, 9.0, -1.0, 9.0)
    assert cfg.world.obstacles == ()


# the eight RFNN knobs `planner.rfnn.readings` sets, and their values in each reading
READ_KNOBS = (
    "firing",
    "obstacle_input",
    "first_updates",
    "output_headroom",
    "start_speeds",
    "warm_start",
    "length_tolerance",
    "clearance_recovery",
)


def _knobs(cfg: Config) -> dict:
    return {k: getattr(cfg.planner.rfnn, k) for k in READ_KNOBS}


def test_the_route_layer_reads_mjnav_and_the_single_layer_the_paper():
    mjnav = {
        "firing": "normalised",
        "obstacle_input": "threat",
        "first_updates": 10,
        "output_headroom": 2.0,
        "start_speeds": (1.0, 0.75),
        "warm_start": True,
        "length_tolerance": 0.02,
        "clearance_recovery": "ahead",
    }
    paper = {
        "firing": "product",
        "obstacle_input": "nearest",
        "first_updates": 3,  # updates_per_step: the first step as every other
        "output_headroom": 1.0,
        "start_speeds": (1.0,),
        "warm_start": False,
        "length_tolerance": 0.0,
        "clearance_recovery": "any",  # the paper prints no such row: mjnav's before M11
    }
    grid = config_from_dict({})
    assert grid.planner.rfnn.route == "grid" and grid.planner.rfnn.readings == "mjnav"
    assert _knobs(grid) == mjnav
    single = load_config("paper-static", ['planner.rfnn.route="none"'])
    assert single.planner.rfnn.readings == "paper"
    assert _knobs(single) == paper
    both = load_config(
        "paper-static", ['planner.rfnn.route="none"', 'planner.rfnn.readings="mjnav"']
    )
    assert _knobs(both) == mjnav
    routed_paper = config_from_dict({"planner": {"rfnn": {"readings": "paper"}}})
    assert routed_paper.planner.rfnn.route == "grid" and _knobs(routed_paper) == paper


def test_a_knob_set_by_hand_wins_over_the_reading():
    raw = {"planner": {"rfnn": {"route": "none", "firing": "normalised", "updates_per_step": 5}}}
    rfnn = config_from_dict(raw).planner.rfnn
    assert rfnn.readings == "paper"
    assert rfnn.firing == "normalised"  # set
    assert rfnn.obstacle_input == "nearest"  # the paper's
    assert rfnn.first_updates == 5  # the paper's: updates_per_step
    rfnn = config_from_dict({"planner": {"rfnn": {"first_updates": 20}}}).planner.rfnn
    assert (rfnn.readings, rfnn.first_updates, rfnn.warm_start) == ("mjnav", 20, True)


def test_a_resolved_reading_round_trips_and_a_bad_one_is_named():
    cfg = load_config("paper-dynamic", ['planner.rfnn.route="none"'])
    data = config_to_dict(cfg)
    assert data["planner"]["rfnn"]["readings"] == "paper"
    assert data["planner"]["rfnn"]["start_speeds"] == [1.0]
    assert config_from_dict(data) == cfg
    e = _error({"planner": {"rfnn": {"readings": "printed"}}})
    assert str(e) == "<dict>: planner.rfnn.readings = 'printed': allowed: auto, mjnav, paper"


def test_builtin_scenarios():
    names = builtin_scenarios()
    assert {"paper-static", "paper-dynamic", "paper-indoor"} <= set(names)
    assert names["paper-static"].startswith("Fig. 7 reconstruction")
    assert names["paper-dynamic"].startswith("Fig. 14 reconstruction")
    assert names["paper-indoor"].startswith("Fig. 18 reconstruction")


def test_load_paper_static():
    cfg = load_config("paper-static")
    assert cfg.scenario.name == "paper-static"
    assert cfg.scenario.time_limit == 60.0
    assert cfg.world.start == (0.0, 0.0, 0.0)
    assert cfg.world.target.position == (7.0, 7.14)
    assert [ob.center for ob in cfg.world.obstacles] == [(2.0, 2.2), (3.9, 3.7), (5.4, 5.7)]
    assert [ob.radius for ob in cfg.world.obstacles] == [0.5, 0.6, 0.45]
    assert all(ob.path is None for ob in cfg.world.obstacles)


def test_load_paper_dynamic_and_indoor():
    dyn = load_config("paper-dynamic")
    assert dyn.world.target.path.mode == "stop"
    assert dyn.world.target.path.waypoints == ((7.0, 7.14), (5.5, 7.8))
    assert [ob.path.speed for ob in dyn.world.obstacles] == [0.12, 0.1, 0.15]
    indoor = load_config("paper-indoor")
    assert indoor.world.bounds == (-1.0, 8.0, -2.5, 2.5)
    assert indoor.world.obstacles[3].shape == "box"
    assert indoor.world.obstacles[3].yaw == 0.3


# --------------------------------------------------------------------------- errors


def _error(raw: dict) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        config_from_dict(raw)
    assert isinstance(info.value, UserError)
    return info.value


def test_unknown_key():
    e = _error({"robot": {"foo": 1}})
    assert "robot.foo" in str(e)
    assert "unknown key" in str(e)
    assert str(e) == (
        "<dict>: robot.foo = 1: unknown key; allowed keys: radius, half_track, "
        "wheel_speed_max, v_max, omega_max, safety_margin"
    )
    assert (e.source, e.key, e.value) == ("<dict>", "robot.foo", 1)


def test_unknown_top_level_table_and_nested_key():
    assert str(_error({"robots": {}})).startswith("<dict>: robots = {}: unknown key; allowed")
    e = _error({"planner": {"astar": {"resolutio": 0.1}}})
    assert e.key == "planner.astar.resolutio"


def test_wrong_type():
    e = _error({"loop": {"beta": "big"}})
    assert "loop.beta" in str(e)
    assert "expected a number" in str(e)
    assert str(e) == "<dict>: loop.beta = 'big': expected a number"


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"loop": {"beta": True}}, "<dict>: loop.beta = True: expected a number"),
        (
            {"loop": {"max_plan_failures": 2.5}},
            "<dict>: loop.max_plan_failures = 2.5: expected an integer",
        ),
        (
            {"planner": {"astar": {"smooth": 1}}},
            "<dict>: planner.astar.smooth = 1: expected true or false",
        ),
        ({"planner": {"kind": 3}}, "<dict>: planner.kind = 3: expected a string"),
        ({"robot": 5}, "<dict>: robot = 5: expected a table"),
        ({"world": {"start": "origin"}}, "<dict>: world.start = 'origin': expected an array"),
        ({"world": {"start": [0, "x", 0]}}, "<dict>: world.start[1] = 'x': expected a number"),
        ({"loop": {"beta": float("nan")}}, "<dict>: loop.beta = nan: expected a finite number"),
    ],
)
def test_other_type_errors(raw, message):
    assert str(_error(raw)) == message


def test_out_of_range():
    e = _error({"robot": {"radius": -1}})
    assert "robot.radius = -1" in str(e)
    assert "allowed: > 0" in str(e)
    assert str(e) == "<dict>: robot.radius = -1: allowed: > 0"


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ({"robot": {"radius": 0}}, "<dict>: robot.radius = 0: allowed: > 0"),
        (
            {"planner": {"astar": {"resolution": 2.0}}},
            "<dict>: planner.astar.resolution = 2.0: allowed: > 0 and <= 1.0",
        ),
        (
            {"loop": {"max_plan_failures": 0}},
            "<dict>: loop.max_plan_failures = 0: allowed: >= 1 and <= 100000",
        ),
        (
            {"loop": {"q_delta_far": [0.2, -1.0, 0.0, 0.0]}},
            "<dict>: loop.q_delta_far[1] = -1.0: allowed: >= 0",
        ),
        (
            {"world": {"obstacles": [{"size": [1.0, 0.0]}]}},
            "<dict>: world.obstacles[0].size[1] = 0.0: allowed: > 0",
        ),
    ],
)
def test_other_range_errors(raw, message):
    assert str(_error(raw)) == message


def test_range_edges_accepted():
    cfg = config_from_dict(
        {
            "loop": {"control_period": 1.0},
            "tracker": {"pid": {"kp_dist": 0}},
            "planner": {"astar": {"resolution": 1}},
        }
    )
    assert cfg.loop.control_period == 1.0
    assert cfg.tracker.pid.kp_dist == 0.0
    assert isinstance(cfg.planner.astar.resolution, float)


def test_wrong_array_length():
    e = _error({"world": {"start": [0.0, 0.0]}})
    assert str(e) == "<dict>: world.start = [0.0, 0.0]: expected an array of 3 numbers"
    e = _error({"world": {"bounds": [0, 1, 2, 3, 4]}})
    assert str(e) == "<dict>: world.bounds = [0, 1, 2, 3, 4]: expected an array of 4 numbers"


def test_bad_choice():
    e = _error({"planner": {"kind": "dijkstra"}})
    assert "allowed: astar, rfnn, opti" in str(e)
    assert str(e) == "<dict>: planner.kind = 'dijkstra': allowed: astar, rfnn, opti"
    e = _error({"world": {"obstacles": [{"center": [5, 5], "path": {"mode": "bounce"}}]}})
    assert str(e) == (
        "<dict>: world.obstacles[0].path.mode = 'bounce': allowed: pingpong, loop, stop"
    )


def test_start_inside_obstacle():
    e = _error(
        {
            "world": {
                "start": [0.0, 0.0, 0.0],
                "target": {"position": [5.0, 5.0]},
                "obstacles": [{"center": [0.3, 0.0], "radius": 0.5}],
            }
        }
    )
    assert "the start is inside obstacle world.obstacles[0]" in str(e)
    assert str(e) == (
        "<dict>: world.start = [0.0, 0.0, 0.0]: the start is inside obstacle "
        "world.obstacles[0] (clearance -0.2 m < robot radius 0.25 m)"
    )


def test_start_within_robot_radius_of_second_obstacle():
    e = _error(
        {
            "world": {
                "target": {"position": [5.0, 5.0]},
                "obstacles": [{"center": [5.0, 0.0]}, {"center": [0.0, 0.6]}],
            }
        }
    )
    assert "the start is inside obstacle world.obstacles[1] (clearance 0.1 m" in str(e)


def test_start_against_the_wall():
    e = _error({"world": {"start": [-0.9, 0.0, 0.0], "target": {"position": [5.0, 5.0]}}})
    assert "the start is inside the arena wall (clearance 0.1 m < robot radius 0.25 m)" in str(e)


def test_target_inside_obstacle():
    e = _error(
        {
            "world": {
                "target": {"position": [5.0, 5.0]},
                "obstacles": [{"shape": "box", "center": [5.2, 5.0], "size": [1, 1]}],
            }
        }
    )
    assert "the target is inside obstacle world.obstacles[0]" in str(e)
    assert e.key == "world.target.position"
    assert str(e).startswith("<dict>: world.target.position = ")
    assert str(e).endswith(": the target is inside obstacle world.obstacles[0]")


def test_target_close_to_obstacle_is_allowed():
    cfg = config_from_dict(
        {
            "world": {
                "target": {"position": [5.0, 5.0]},
                "obstacles": [{"center": [5.6, 5.0], "radius": 0.5}],
            }
        }
    )
    assert cfg.world.target.position == (5.0, 5.0)


def test_start_outside_bounds():
    e = _error({"world": {"start": [20.0, 0.0, 0.0], "target": {"position": [5.0, 5.0]}}})
    assert str(e) == (
        "<dict>: world.start = [20.0, 0.0, 0.0]: the start must lie inside world.bounds "
        "[-1.0, 9.0, -1.0, 9.0]"
    )


def test_target_outside_bounds():
    e = _error({"world": {"target": {"position": [5.0, -3.0]}}})
    assert e.key == "world.target.position"
    assert str(e).endswith(": the target must lie inside world.bounds [-1.0, 9.0, -1.0, 9.0]")


@pytest.mark.parametrize(
    ("world", "message"),
    [
        (
            {"target": {"position": [5.0, 5.0]}, "obstacles": [{"center": [5.2, 5.0]}]},
            "<dict>: world.target.position = [5.0, 5.0]: the target is inside obstacle "
            "world.obstacles[0]",
        ),
        (
            {"target": {"position": [5.0, -3.0]}},
            "<dict>: world.target.position = [5.0, -3.0]: the target must lie inside world.bounds "
            "[-1.0, 9.0, -1.0, 9.0]",
        ),
    ],
)
def test_target_error_messages_show_plain_numbers(world, message):
    assert str(_error({"world": world})) == message


def test_bounds_must_be_ordered():
    e = _error({"world": {"bounds": [5, 0, 0, 5]}})
    assert str(e) == ("<dict>: world.bounds = [5.0, 0.0, 0.0, 5.0]: need xmin < xmax, ymin < ymax")


def test_moving_obstacle_needs_a_waypoint():
    e = _error(
        {
            "world": {
                "target": {"position": [5.0, 5.0]},
                "obstacles": [{"center": [3, 3], "path": {"speed": 1.0}}],
            }
        }
    )
    assert str(e) == "<dict>: world.obstacles[0].path.waypoints = []: need at least one waypoint"


def test_source_is_named():
    with pytest.raises(ConfigError, match=r"^scen\.toml: robot\.radius = -1: allowed: > 0$"):
        config_from_dict({"robot": {"radius": -1}}, source="scen.toml")


# --------------------------------------------------------------------------- overrides


@pytest.mark.parametrize(
    ("text", "parts", "value"),
    [
        ("tracker.pid.kp_heading=3", ["tracker", "pid", "kp_heading"], 3),
        ("loop.beta=0.75", ["loop", "beta"], 0.75),
        ("loop.beta = -1e-2", ["loop", "beta"], -0.01),
        ("world.start=[1, 2, 0.5]", ["world", "start"], [1, 2, 0.5]),
        ("planner.kind=astar", ["planner", "kind"], "astar"),
        ('scenario.name="my run"', ["scenario", "name"], "my run"),
        ("scenario.name=my run", ["scenario", "name"], "my run"),
        ("planner.astar.smooth=false", ["planner", "astar", "smooth"], False),
        ("scenario.description=a=b", ["scenario", "description"], "a=b"),
    ],
)
def test_parse_override(text, parts, value):
    got_parts, got_value = parse_override(text)
    assert got_parts == parts
    assert got_value == value
    assert type(got_value) is type(value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("loop.beta", "--set 'loop.beta': expected key.path=value"),
        ("loop..beta=1", "--set 'loop..beta=1': empty part in the key path"),
        ("=1", "--set '=1': empty part in the key path"),
    ],
)
def test_parse_override_errors(text, message):
    with pytest.raises(UserError) as info:
        parse_override(text)
    assert str(info.value) == message


def test_apply_overrides_nested_paths():
    raw = {"loop": {"beta": 1.0}}
    out = apply_overrides(
        raw,
        [
            "planner.astar.resolution=0.1",
            "loop.beta=0.3",
            "robot.radius=0.2",
            "world.start=[1.0, 1.0, 0.0]",
        ],
    )
    assert out == {
        "loop": {"beta": 0.3},
        "planner": {"astar": {"resolution": 0.1}},
        "robot": {"radius": 0.2},
        "world": {"start": [1.0, 1.0, 0.0]},
    }


def test_apply_overrides_later_wins():
    assert apply_overrides({}, ["loop.beta=1", "loop.beta=2"]) == {"loop": {"beta": 2}}


def test_apply_overrides_not_a_table():
    with pytest.raises(UserError) as info:
        apply_overrides({"loop": {"beta": 1}}, ["loop.beta.x=1"])
    assert str(info.value) == "--set 'loop.beta.x=1': beta is not a table"


def test_load_config_with_overrides():
    cfg = load_config(
        "paper-static",
        [
            "robot.radius=0.3",
            "planner.astar.cruise_speed=0.4",
            "world.start=[0.0, 0.5, 1.0]",
            "tracker.kind=pid",
        ],
    )
    assert cfg.robot.radius == 0.3
    assert cfg.planner.astar.cruise_speed == 0.4
    assert cfg.world.start == (0.0, 0.5, 1.0)
    assert cfg.world.target.position == (7.0, 7.14)  # the rest is the file


def test_load_config_bad_override_is_a_config_error():
    with pytest.raises(ConfigError) as info:
        load_config("paper-static", ["robot.radius=-1"])
    assert str(info.value) == "<built-in paper-static>: robot.radius = -1: allowed: > 0"
    with pytest.raises(ConfigError, match=r"unknown key"):
        load_config("paper-static", ["robot.foo=1"])
    with pytest.raises(ConfigError, match=r"planner\.kind = 'astr': allowed: astar, rfnn, opti"):
        load_config("paper-static", ["planner.kind=astr"])


# --------------------------------------------------------------------------- files


def test_malformed_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[world\nstart = [0, 0, 0]\n")
    with pytest.raises(UserError) as info:
        load_config(str(path))
    assert not isinstance(info.value, ConfigError)
    assert str(info.value).startswith(f"{path}: malformed TOML: ")


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(UserError) as info:
        load_config(str(path))
    assert str(info.value) == f"{path}: no such scenario file"


def test_unknown_builtin():
    with pytest.raises(UserError) as info:
        load_config("paper-statik")
    msg = str(info.value)
    assert msg.startswith("paper-statik: no such built-in scenario; built-in: ")
    assert "paper-static" in msg and msg.endswith("(or give a path to a .toml file)")


def test_toml_file_loads_and_is_named_after_its_stem(tmp_path):
    path = tmp_path / "corridor.toml"
    path.write_text(
        "[world]\nbounds = [0.0, 10.0, 0.0, 2.0]\nstart = [1.0, 1.0, 0.0]\n"
        "target = { position = [9.0, 1.0] }\n\n[robot]\nradius = 0.3\n"
    )
    cfg = load_config(str(path))
    assert cfg.scenario.name == "corridor"
    assert cfg.world.bounds == (0.0, 10.0, 0.0, 2.0)
    assert cfg.robot.radius == 0.3


def test_toml_file_errors_name_the_file(tmp_path):
    path = tmp_path / "bad_value.toml"
    path.write_text("[loop]\nbeta = 'big'\n")
    with pytest.raises(ConfigError) as info:
        load_config(str(path))
    assert str(info.value) == f"{path}: loop.beta = 'big': expected a number"


# --------------------------------------------------------------------------- round trip


@pytest.mark.parametrize("name", ["paper-static", "paper-dynamic", "paper-indoor"])
def test_round_trip_builtin(name):
    cfg = load_config(name)
    data = config_to_dict(cfg)
    assert json.loads(json.dumps(data)) == data  # plain data
    assert config_from_dict(data) == cfg


def test_round_trip_with_every_kind_of_field():
    cfg = config_from_dict(
        {
            "scenario": {"name": "rt", "time_limit": 12.5},
            "world": {
                "target": {
                    "position": [4.0, 4.0],
                    "path": {"waypoints": [[4.0, 4.0], [5.0, 4.0]], "speed": 0.1},
                },
                "obstacles": [
                    {
                        "shape": "box",
                        "center": [2.0, 3.0],
                        "size": [0.5, 2.0],
                        "yaw": 0.4,
                        "name": "b",
                    }
                ],
            },
            "disturbance": {
                "model": "custom",
                "mean": [0.1, 0.0],
                "variance": [0.01, 0.02],
                "enters": "state",
            },
            "planner": {"astar": {"smooth": False}},
            "loop": {"max_plan_failures": 3},
        }
    )
    data = config_to_dict(cfg)
    assert data["world"]["obstacles"][0]["size"] == [0.5, 2.0]
    assert data["world"]["obstacles"][0]["path"] is None
    assert data["world"]["target"]["path"]["waypoints"] == [[4.0, 4.0], [5.0, 4.0]]
    back = config_from_dict(data)
    assert back == cfg
    assert back.world.obstacles[0] == ObstacleConfig(
        shape="box", center=(2.0, 3.0), size=(0.5, 2.0), yaw=0.4, name="b"
    )
    assert back.loop.max_plan_failures == 3


@pytest.mark.parametrize("value", ["5", "'x'"])
def test_scenario_not_a_table_is_a_config_error(tmp_path, value):
    path = tmp_path / "s.toml"
    path.write_text(f"scenario = {value}\n")
    with pytest.raises(ConfigError, match=r"s\.toml: scenario = .*: expected a table$"):
        load_config(str(path))
