"""The serial link end to end: emulator processes on ptys, the host backend, faults, timing.

Every test starts and stops its own `mjnav vehicle-sim` (mjnav.plants.serial.Emulator).

Timing: the tests of the default suite check behaviour (the period is met on average, p99
jitter under half the period, frames delivered, the watchdog trips once); the tight figures
that need an idle machine (p99 jitter under 2 ms, the watchdog within 200 ms) are the
``realtime`` tests, run on their own (``pytest -m realtime``; CI runs them in a separate step
that retries once), and `experiments/bench_link.py` reports them with their goals.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
import serial

from mjnav.build import build_plant
from mjnav.config import load_config
from mjnav.disturbance import Disturbance
from mjnav.link import protocol as p
from mjnav.plants.serial import Emulator


def _cfg(*extra: str):
    return load_config("paper-static", ['plant.kind="serial"', *extra])


def _plant(cfg, port=None):
    return build_plant(cfg, Disturbance(cfg.disturbance, np.random.default_rng(0)), port=port)


@pytest.fixture
def emulators():
    started: list[Emulator] = []
    yield started
    for emu in started:
        emu.stop()
        assert emu.proc.poll() is not None  # never leave one running


HALF_PERIOD_MS = 10.0  # [ms] a loose bound on p99 jitter: only a real regression fails it


def _watchdog_trip(emulators, tmp_path) -> tuple[float, list]:
    """Drive at 5 rad/s for 1.5 s, pull the cable; (seconds from the last valid Command to the
    trip, by the emulator's own log; the last telemetry speeds before the unplug)."""
    emu = Emulator(_cfg(), log=tmp_path / "vehicle.log")
    emulators.append(emu)
    port = serial.serial_for_url(emu.port, timeout=0)
    dec = p.StreamDecoder()
    speeds = []
    next_t = time.monotonic()
    for seq in range(75):  # 1.5 s of 5 rad/s on both wheels at 50 Hz
        port.write(p.encode(p.Command(seq, time.monotonic(), 5.0, 5.0)))
        for m in dec.feed(port.read(port.in_waiting or 0)):
            if isinstance(m, p.Telemetry):
                speeds.append((m.speed_left, m.status))
        next_t += 0.02
        time.sleep(max(0.0, next_t - time.monotonic()))
    port.close()  # the cable is pulled at the host's end
    time.sleep(0.5)
    emu.stop()
    events = emu.events()
    trips = [e for e in events if e["event"] == "watchdog_tripped"]
    assert len(trips) == 1
    assert trips[0]["wheel_speed"][0] > 4.0  # it was driving when it stopped
    moving = [s for s, st in speeds[-20:]]
    assert np.mean(moving) == pytest.approx(5.0, abs=0.5)
    assert all(not st & p.WATCHDOG_TRIPPED for _, st in speeds[-20:])
    return trips[0]["after"], speeds


@pytest.mark.slow
def test_watchdog_stops_motors_after_the_last_frame(emulators, tmp_path):
    after, _ = _watchdog_trip(emulators, tmp_path)
    # the trip is decided on the first tick whose successor would pass 200 ms; on a busy
    # machine ticks come late, so here only that it tripped about then (2.5x would be a bug)
    assert 0.17 < after < 0.5


@pytest.mark.realtime
def test_watchdog_stops_motors_within_200ms_of_last_frame(emulators, tmp_path):
    after, _ = _watchdog_trip(emulators, tmp_path)
    assert 0.17 < after <= 0.200  # from the emulator's own log


@pytest.mark.slow
def test_host_records_fault_and_reconnects_to_restarted_emulator(emulators, tmp_path):
    link = tmp_path / "vehicle"
    cfg = _cfg()
    emulators.append(Emulator(cfg, link=link))
    plant = _plant(cfg, port=str(link))
    try:
        s = plant.reset(np.zeros(3))
        for _ in range(10):
            s = plant.step(np.array([0.3, 0.0]))
        assert s.record["link_ok"] and s.pose[0] > 0.05
        emulators[0].stop()  # closes the pty master: an unplug
        events = []
        for _ in range(20):
            s = plant.step(np.array([0.3, 0.0]))
            events += [e["event"] for e in s.events]
            if "link_fault" in events:
                break
        assert "link_fault" in events and not s.record["link_ok"]
        emulators.append(Emulator(cfg, link=link))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 8.0:
            s = plant.step(np.array([0.3, 0.0]))
            events += [e["event"] for e in s.events]
            if s.record["link_ok"]:
                break
        assert "link_reconnected" in events and s.record["link_ok"]
        frames = s.record["link_frames"]
        for _ in range(5):
            s = plant.step(np.array([0.3, 0.0]))
        assert s.record["link_frames"] >= frames + 20  # telemetry and truth flow again
        summary = plant.link_summary()
        assert summary["faults"] >= 1 and summary["reconnects"] >= 1
    finally:
        plant.close()


@pytest.mark.slow
def test_run_record_complete_after_unplug(tmp_path, monkeypatch):
    import mjnav.study.batch as batch

    navs = []

    def build(cfg, seed):
        nav = batch_build(cfg, seed)
        navs.append(nav)
        return nav

    batch_build = batch.build_navigator
    monkeypatch.setattr(batch, "build_navigator", build)

    def on_step(t):
        emu = navs[0].plant.emulator
        if t > 1.0 and emu.proc.poll() is None:
            emu.stop()

    cfg = _cfg("scenario.time_limit=3.0", 'tracker.kind="pid"', 'planner.kind="astar"')
    out = tmp_path / "run"
    summary = batch.run_seeds(cfg, [0], out, plot=False, on_step=on_step)
    run = out / "seed-0"
    assert (run / "result.json").exists() and (run / "COMPLETE").exists()
    result = json.loads((run / "result.json").read_text())
    assert result["link"]["faults"] >= 1
    events = [json.loads(x)["event"] for x in (run / "events.jsonl").read_text().splitlines()]
    assert "link_fault" in events and "link_summary" in events
    assert summary["runs"][0]["outcome"] == "timeout"
    assert navs[0].plant.emulator.proc.poll() is not None


@pytest.mark.realtime
def test_command_period_both_ends(emulators):
    cfg = _cfg()
    plant = _plant(cfg)
    try:
        plant.reset(np.zeros(3))
        t0 = time.monotonic()
        while time.monotonic() - t0 < 12.0:
            plant.step(np.array([0.3, 0.2 * np.sin(time.monotonic())]))
        summary = plant.link_summary()
    finally:
        plant.close()
    assert plant.emulator.proc.poll() is not None
    assert summary["commands_sent"] > 550
    assert summary["host_period_mean_ms"] == pytest.approx(20.0, abs=0.2)
    assert summary["host_period_p99_jitter_ms"] < 2.0
    assert summary["vehicle_period_mean_ms"] == pytest.approx(20.0, abs=0.2)
    assert summary["vehicle_period_p99_jitter_ms"] < 2.0
    assert summary["crc_rejects"] == 0 and summary["vehicle_rejects"] == 0
    assert 0 < summary["rtt_mean_ms"] < 25.0


def test_loop_url_without_vehicle_refuses_to_start_blind():
    from mjnav.errors import UserError

    cfg = _cfg("plant.serial.timeout=0.2")
    plant = _plant(cfg, port="loop://")  # loopback: our own Commands come back, no telemetry
    try:
        with pytest.raises(UserError, match=r"^--port loop://: no telemetry .* within 0.8 s$"):
            plant.reset(np.zeros(3))
    finally:
        summary = plant.link_summary()
        plant.close()
    assert summary["commands_sent"] >= 30  # it kept sending (zero) commands at 50 Hz
    assert summary["faults"] >= 1  # no telemetry for longer than the timeout
    assert summary["rtt_mean_ms"] != summary["rtt_mean_ms"]  # NaN: nothing ever echoed


def test_bad_port_is_one_line_user_error():
    from mjnav.errors import UserError

    with pytest.raises(UserError, match=r"^--port /nonexistent/tty: cannot open: .*"):
        _plant(_cfg(), port="/nonexistent/tty")


@pytest.mark.slow
def test_table5_writes_both_columns_with_paper_values(tmp_path):
    from mjnav.experiments.table5 import run_table5

    result = run_table5([0], tmp_path, overrides=["scenario.time_limit=2.0"])
    rows = {(r["row"], r["source"]): r for r in result["rows"]}
    sim = rows[("simulation (MuJoCo)", "mjnav")]
    link = rows[("over the serial link", "mjnav")]
    assert sim["host_period_mean_ms"] is None  # no link in simulation
    assert link["host_period_mean_ms"] is not None  # recorded (its figure: the realtime tests)
    assert link["sim_time_s"] == pytest.approx(2.0, abs=0.11)
    paper_sim, paper_link = (
        rows[("simulation (MuJoCo)", "paper")],
        rows[("over the serial link", "paper")],
    )
    assert [paper_sim[k] for k in ("predicted_distance_m", "path_length_m", "plan_steps")] == [
        15.186,
        15.606,
        153,
    ]
    assert paper_link["computation_s"] == 0.539 and paper_link["sim_time_s"] == 65
    assert (
        paper_sim["prediction_cost"] == "7.253 (6)" and paper_link["prediction_cost"] == "0.727 (2)"
    )
    assert sim["prediction_cost"] == f"{sim['prediction_cost_s']:.3f} ({sim['plans']:.0f})"
    md = (tmp_path / "table5.md").read_text()
    for text in ("0.551", "0.539", "15.606", "7.577", "0.230", "0.156", "102.00", "65.00"):
        assert text in md, text
    assert "scenario paper-indoor" in md  # section 5.5's world, not paper-static


@pytest.mark.slow
def test_corrupted_bytes_are_rejected_and_navigation_succeeds(emulators, tmp_path):
    from mjnav.link.framelog import read_frame_log
    from mjnav.study.batch import run_seeds

    over = (
        "world.target.position=[2.5, 0.0]",
        "scenario.time_limit=15.0",
        'planner.kind="astar"',
        'tracker.kind="pid"',
    )
    # 10% of bytes replaced in both directions: 9 frames in 10 are damaged (Telemetry: 71 bytes)
    vehicle_log = tmp_path / "vehicle-frames.jsonl"
    extra = ("--corrupt", "0.1", "--frame-log", str(vehicle_log))
    emu = Emulator(
        _cfg(*over), link=tmp_path / "vehicle", log=tmp_path / "vehicle.log", extra=extra
    )
    emulators.append(emu)
    host_log = tmp_path / "host-frames.jsonl"
    cfg = _cfg(*over, f'plant.serial.port="{emu.port}"', f'plant.serial.frame_log="{host_log}"')
    summary = run_seeds(cfg, [0], tmp_path / "run", plot=False)
    emu.stop()
    run = summary["runs"][0]
    assert run["outcome"] == "reached"
    link = run["link"]
    # pieces that failed on their own (a hit delimiter, a byte turned 0x00): one in ten or so
    assert link["crc_rejects"] + link["framing_rejects"] > 0.05 * link["frames"]
    assert link["vehicle_rejects"] > 0.03 * link["vehicle_frames"]  # the vehicle saw it too
    assert link["fec_corrected"] > 0.8 * link["frames"]  # most frames needed repair
    # repairs wait while a send is due: the sender keeps its deadlines through the damage
    # (on an idle machine p99 0.1 ms: experiments/bench_link.py --corrupt 0.1, goal < 2 ms)
    assert link["host_period_mean_ms"] == pytest.approx(20.0, abs=1.0)
    assert link["host_period_p99_jitter_ms"] < HALF_PERIOD_MS
    host, vehicle = read_frame_log(host_log), read_frame_log(vehicle_log)

    def frames(log, way):
        return [(f["type"], f["seq"], f["payload"]) for f in log if f["dir"] == way]

    # no bad frame accepted: every frame one end accepted is, byte for byte, one the other sent
    assert set(frames(host, "rx")) <= set(frames(vehicle, "tx"))
    assert set(frames(vehicle, "rx")) <= set(frames(host, "tx"))

    def delivered(kind, sender, receiver):  # while the receiver was listening
        got = [f for f in receiver if f["dir"] == "rx" and f["type"] == kind]
        t0, t1 = got[0]["t"], got[-1]["t"]  # both ends share CLOCK_MONOTONIC
        sent = [f for f in sender if f["dir"] == "tx" and f["type"] == kind]
        return len(got) / sum(t0 - 0.1 <= f["t"] <= t1 for f in sent)

    # and the FEC delivered (97.5% of Telemetry, 99% of Commands in test_link_protocol.py)
    assert delivered("Telemetry", vehicle, host) > 0.9
    assert delivered("Command", host, vehicle) > 0.9


@pytest.mark.slow
def test_lidar_over_the_link_localises_as_well_as_in_simulation(tmp_path):
    from mjnav.study.batch import run_seeds

    over = (
        "world.target.position=[2.5, 0.0]",
        "scenario.time_limit=15.0",
        'sensing.kind="lidar"',
        'planner.kind="astar"',
        'tracker.kind="pid"',
    )
    link = run_seeds(_cfg(*over), [0], tmp_path / "link", plot=False)["runs"][0]
    sim = run_seeds(
        load_config("paper-static", ['plant.kind="mujoco"', *over]), [0], tmp_path / "sim",
        plot=False,
    )["runs"][0]  # fmt: skip
    assert link["outcome"] == sim["outcome"] == "reached"
    print(
        link["localization_rmse_m"],
        sim["localization_rmse_m"],
        link["link"]["scans"],
        link["sim_time_s"],
    )
    # the filter ran on the host on scans and encoders that came over the pty
    assert link["link"]["scans"] >= 0.75 * 10 * link["sim_time_s"]  # 10 Hz LIDAR (late ticks)
    assert link["localization_rmse_m"] < 0.05
    assert link["localization_rmse_m"] <= 1.5 * sim["localization_rmse_m"] + 0.005


@pytest.mark.slow
def test_motor_fault_is_an_event_and_the_host_commands_nothing(emulators, tmp_path):
    from mjnav.study.batch import run_seeds

    over = ("scenario.time_limit=3.0", 'planner.kind="astar"', 'tracker.kind="pid"')
    emu = Emulator(
        _cfg(*over),
        link=tmp_path / "vehicle",
        log=tmp_path / "vehicle.log",
        extra=("--motor-fault-at", "1.0"),
    )
    emulators.append(emu)
    frames = tmp_path / "host-frames.jsonl"
    cfg = _cfg(*over, f'plant.serial.port="{emu.port}"', f'plant.serial.frame_log="{frames}"')
    run = run_seeds(cfg, [0], tmp_path / "run", plot=False)["runs"][0]
    emu.stop()
    assert run["outcome"] == "timeout"
    from mjnav.link.framelog import read_frame_log

    sent = [f for f in read_frame_log(frames) if f["dir"] == "tx" and f["type"] == "Command"]
    last = [p.decode_payload(bytes.fromhex(f["payload"])) for f in sent[-50:]]  # the last 1 s
    assert all((c.left, c.right) == (0.0, 0.0) for c in last)  # the host commands nothing
    # and it did before the fault (the commands before the last second: the host's start-up,
    # zeros, may take more than a second on a busy machine)
    moving = [p.decode_payload(bytes.fromhex(f["payload"])) for f in sent[:-50]]
    assert any(c.left != 0.0 for c in moving)
    rec = tmp_path / "run/seed-0"
    events = [json.loads(x) for x in (rec / "events.jsonl").read_text().splitlines()]
    fault = [e for e in events if e["event"] == "motor_fault"]
    assert len(fault) == 1 and 1.0 <= fault[0]["t"] <= 1.5  # the first step that saw it
    steps = [json.loads(x) for x in (rec / "steps.jsonl").read_text().splitlines()]
    after = [s for s in steps if s["link_motor_fault"]]
    assert after and after[0]["t"] <= 1.5
    assert all(max(abs(v) for v in s["velocity"]) < 0.01 for s in after[3:])  # it stood still
    moved = np.hypot(*np.subtract(after[-1]["pose"][:2], after[3]["pose"][:2]))
    assert moved < 0.005  # stopped: nothing moves it after the fault
    assert [e["event"] for e in emu.events()].count("motor_fault") == 1  # the vehicle's log


@pytest.mark.slow
def test_fec_mismatch_refuses_to_start_and_says_why(emulators, tmp_path):
    from mjnav.errors import UserError

    emu = Emulator(_cfg(), link=tmp_path / "vehicle", extra=("--fec", "0"))
    emulators.append(emu)
    plant = _plant(_cfg("plant.serial.timeout=0.25"), port=emu.port)
    try:
        with pytest.raises(UserError) as info:
            plant.reset(np.zeros(3))
    finally:
        plant.close()
    assert str(info.value).startswith(
        f"--port {emu.port}: no telemetry from the vehicle within 1 s"
    )
    assert "a vehicle that does not use plant.serial.fec = 24" in str(info.value)


def test_a_real_vehicle_is_never_steered_by_truth_it_does_not_send():
    """A vehicle that is not the emulator (no SIM_ONLY flag, no SimTruth) and truth sensing:
    refused at reset with one line, before anything moves."""
    import os
    import threading

    from mjnav.errors import UserError
    from mjnav.plants.vehicle_sim import open_pty

    master, slave, name = open_pty(None)
    stop = threading.Event()

    def vehicle():  # a bare firmware: Telemetry at 50 Hz, status 0
        seq = 0
        while not stop.is_set():
            tel = p.Telemetry(seq, seq * 0.02, 0xFFFF, 0.0, 0, 0, 0.0, 0.0, 0.0, 0)
            try:
                os.write(master, p.encode(tel))
            except OSError:
                return
            seq = (seq + 1) & 0xFFFF
            time.sleep(0.02)

    thread = threading.Thread(target=vehicle, daemon=True)
    thread.start()
    plant = _plant(_cfg(), port=name)
    try:
        with pytest.raises(UserError) as info:
            plant.reset(np.zeros(3))
        summary = plant.link_summary()
    finally:
        plant.close()
        stop.set()
        thread.join(1.0)
        os.close(master)
        os.close(slave)
    assert str(info.value) == (
        f"--sensing truth: the vehicle at --port {name} is not the emulator and sends no "
        "ground truth; localise on the host with --sensing lidar"
    )
    assert summary["frames"] >= 1  # its telemetry did arrive: it is there, just not the emulator
