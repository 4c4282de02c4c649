"""M15: runs in Foxglove. ``mjnav run --mcap`` writes every topic as the run goes, ``mjnav
export`` gives the same messages from the record (a killed run's up to its last step), and
``--live`` serves them to a WebSocket client."""

from __future__ import annotations

import collections
import itertools
import json
import shutil
import struct
import time

import numpy as np
import pytest

pytest.importorskip("foxglove")
mcap_reader = pytest.importorskip("mcap.reader")

from mjnav.cli import main  # noqa: E402
from mjnav.config import load_config  # noqa: E402
from mjnav.record import read_jsonl  # noqa: E402
from mjnav.study.foxglove import TOPICS, export_mcap, start_live  # noqa: E402

SCHEMAS = {
    "/world": "foxglove.SceneUpdate",
    "/world/moving": "foxglove.SceneUpdate",
    "/robot/pose": "foxglove.PoseInFrame",
    "/robot/estimate": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform",
    "/plan": "foxglove.SceneUpdate",
    "/nmpc/horizon": "foxglove.SceneUpdate",
    "/lidar/scan": "foxglove.LaserScan",
    "/pf/particles": "foxglove.PosesInFrame",
    "/metrics": None,  # JSON
    "/events": "foxglove.Log",
}


def _messages(path):
    with open(path, "rb") as f:
        r = mcap_reader.make_reader(f)
        schemas = {}
        out = []
        for schema, channel, msg in r.iter_messages(log_time_order=False):
            schemas[channel.topic] = schema.name if schema is not None else None
            out.append((channel.topic, msg.log_time, bytes(msg.data)))
    return schemas, out


@pytest.fixture(scope="module")
def lidar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mcap") / "run"
    code = main(["run", "paper-indoor", "--plant", "mujoco", "--sensing", "lidar", "--set",
                 "scenario.time_limit=3", "--no-video", "--no-plot", "--mcap", "--out",
                 str(out)])  # fmt: skip
    assert code == 0
    return out / "seed-0"


def test_mcap_of_a_run_holds_every_topic_with_the_records_counts(lidar_run):
    schemas, msgs = _messages(lidar_run / "run.mcap")
    assert set(schemas) == set(TOPICS)
    for topic, name in SCHEMAS.items():
        if name is not None:
            assert schemas[topic] == name
    steps = read_jsonl(lidar_run / "steps.jsonl")
    events = read_jsonl(lidar_run / "events.jsonl")
    count = collections.Counter(topic for topic, _, _ in msgs)
    n = len(steps)
    assert n == 30  # 3 s at 10 Hz
    for topic in ("/robot/pose", "/robot/estimate", "/tf", "/world/moving", "/metrics"):
        assert count[topic] == n, topic
    assert count["/lidar/scan"] == count["/pf/particles"] == sum("sensing_scan" in s for s in steps)
    assert count["/lidar/scan"] >= n - 1
    assert count["/nmpc/horizon"] == sum(s.get("tracker_horizon") is not None for s in steps)
    assert count["/plan"] == sum(e["event"] == "plan" for e in events) >= 1
    assert count["/events"] == len(events)
    assert count["/world"] == 1
    last: dict[str, int] = {}
    for topic, t, _ in msgs:  # in the order written: each topic's time never goes back
        assert t >= last.get(topic, -1), topic
        last[topic] = t
    # simulated time: the last pose at the last step's time
    pose_times = [t for topic, t, _ in msgs if topic == "/robot/pose"]
    assert pose_times[-1] == round(steps[-1]["t"] * 1e9)
    metrics = [json.loads(d) for topic, _, d in msgs if topic == "/metrics"]
    assert metrics[0]["d_g"] == pytest.approx(steps[0]["y"][0])
    assert "J_min" in metrics[0] and len(metrics[0]["disturbance"]) == 2


def test_export_gives_the_same_messages_and_a_killed_runs_up_to_its_end(lidar_run, tmp_path):
    live = _messages(lidar_run / "run.mcap")[1]
    copy = tmp_path / "seed-0"
    shutil.copytree(lidar_run, copy)
    (copy / "run.mcap").unlink()
    assert main(["export", str(copy), "--mcap"]) == 0
    assert _messages(copy / "run.mcap")[1] == live  # topic, time and bytes, in order
    # a killed run: no result, no marker, the last step line cut short
    lines = (copy / "steps.jsonl").read_text().splitlines()
    keep = 17
    (copy / "steps.jsonl").write_text("\n".join(lines[:keep]) + "\n" + lines[keep][:40])
    for name in ("COMPLETE", "result.json", "run.mcap"):
        (copy / name).unlink()
    export_mcap(copy)
    schemas, cut = _messages(copy / "run.mcap")
    count = collections.Counter(topic for topic, _, _ in cut)
    assert count["/robot/pose"] == keep
    t_last = round(json.loads(lines[keep - 1])["t"] * 1e9)
    assert set(schemas) == set(TOPICS)  # the first plan came before the cut
    assert max(t for topic, t, _ in cut if topic == "/robot/pose") == t_last
    kept = [m for m in live if m[0] == "/robot/pose"][:keep]
    assert [m for m in cut if m[0] == "/robot/pose"] == kept


def test_export_needs_a_record_and_a_format(tmp_path, capsys):
    assert main(["export", str(tmp_path), "--mcap"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"mjnav: error: {tmp_path}: no run record here (steps.jsonl or seed-*/)"
    )
    assert main(["export", str(tmp_path)]) == 2
    assert "say what to write: --mcap" in capsys.readouterr().err


def test_live_serves_the_scene_and_a_pose_to_a_websocket_client(lidar_run):
    ws_client = pytest.importorskip("websockets.sync.client")
    cfg = load_config("paper-indoor", ['plant.kind="mujoco"', 'sensing.kind="lidar"'])
    server, log = start_live(cfg, 0, 0.0)
    steps = read_jsonl(lidar_run / "steps.jsonl")
    try:
        url = f"ws://127.0.0.1:{server.port}"
        protocols = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
        with ws_client.connect(url, subprotocols=protocols) as ws:
            channels = {}
            deadline = time.time() + 10
            while time.time() < deadline and "/robot/pose" not in channels:
                msg = ws.recv(timeout=5)
                if isinstance(msg, str) and json.loads(msg).get("op") == "advertise":
                    channels.update({c["topic"]: c["id"] for c in json.loads(msg)["channels"]})
            wanted = {1: "/world", 2: "/robot/pose"}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": k, "channelId": channels[v]} for k, v in wanted.items()]}))  # fmt: skip
            time.sleep(0.3)  # the server takes the subscription
            for rec in steps[:3]:
                log.step(rec)
            got = collections.Counter()
            while time.time() < deadline and (got[1] < 1 or got[2] < 3):
                msg = ws.recv(timeout=5)
                if isinstance(msg, bytes) and msg[0] == 1:  # message data: op, sub id, time
                    sub, t_ns = struct.unpack_from("<IQ", msg, 1)
                    got[sub] += 1
            assert got[1] == 1 and got[2] == 3  # the scene once, a pose per step
            assert t_ns == round(steps[2]["t"] * 1e9)
    finally:
        server.stop()


def test_the_layout_file_opens_the_topics_mjnav_writes():
    from pathlib import Path

    from mjnav.study.foxglove import MAP_TOPIC, METRICS

    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]
    three_d = panels["3D!mjnav"]["topics"]
    assert set(three_d) == ({*TOPICS, MAP_TOPIC} - {"/metrics", "/events", "/tf"})
    fields = {
        p["value"].split(".", 1)[1].split("[")[0]
        for k, v in panels.items()
        if k.startswith("Plot!")
        for p in v["paths"]
    }
    assert fields <= {*METRICS, "disturbance"} and len(fields) >= 10
    assert panels["RosOut!mjnav"]["topicToRender"] == "/events"


def test_an_online_map_run_has_the_occupancy_grid_once_a_second_at_most(tmp_path):
    from mjnav.study.foxglove import MAP_TOPIC

    out = tmp_path / "online"
    code = main(["run", "paper-indoor", "--plant", "mujoco", "--sensing", "lidar", "--set",
                 'sensing.map="online"', "--set", "scenario.time_limit=2.5", "--no-video",
                 "--no-plot", "--mcap", "--out", str(out)])  # fmt: skip
    assert code == 0
    steps = read_jsonl(out / "seed-0" / "steps.jsonl")
    maps = [s["sensing_map"] for s in steps if "sensing_map" in s]
    assert 2 <= len(maps) <= 3  # 2.5 s: at t = 0.1, 1.1, 2.1 when the map changed
    assert all(b["t"] - a["t"] >= 1.0 - 1e-9 for a, b in itertools.pairwise(maps))
    schemas, msgs = _messages(out / "seed-0" / "run.mcap")
    assert schemas[MAP_TOPIC] == "foxglove.Grid"
    grids = [d for topic, _, d in msgs if topic == MAP_TOPIC]
    assert len(grids) == len(maps)
    rows, cols = maps[-1]["shape"]
    import base64
    import zlib

    cells = np.frombuffer(zlib.decompress(base64.b64decode(maps[-1]["occupancy_zlib_b64"])),
                          dtype=np.uint8).reshape(rows, cols)  # fmt: skip
    assert cells.min() < 50 < cells.max()  # free and occupied cells seen, the rest unknown
    assert (cells == 50).mean() > 0.2


@pytest.mark.parametrize(
    ("args", "shown"),
    [(["--live", "70000"], "--live 70000 --live-speed 1.0"),
     (["--live", "8765", "--live-speed", "-1"], "--live 8765 --live-speed -1.0")],
)  # fmt: skip
def test_a_bad_live_option_is_one_line_and_writes_nothing(tmp_path, capsys, args, shown):
    out = tmp_path / "never"
    assert main(["run", "--plant", "kinematic", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"mjnav: error: {shown}: allowed a port 0..65535 and a speed >= 0\n"
    assert not out.exists()
