"""``jaxsoft rig --virtual`` end to end through the CLI dispatcher (a fast stand-in plant)."""

from __future__ import annotations

import json
import os

import jax.numpy as jnp
import numpy as np
import pytest

from hw_bridge import session
from hw_bridge.rig import read_log
from hw_bridge.virtual import LinearTestPlant
from jaxsoft.cli import main


@pytest.fixture
def fast_plant(monkeypatch):
    """Replace the core robot by the quasi-static stand-in (the CLI path is what is under test)."""
    monkeypatch.setattr(session, "_virtual_plant", lambda robot, period: (
        LinearTestPlant(period_s=period), (jnp.array([30.0, 25.0]), jnp.array([0.5, -0.5]))))


def _summary(capsys) -> dict:
    out = capsys.readouterr().out
    return json.loads(out)


def test_rig_virtual_runs_and_logs(fast_plant, tmp_path, capsys):
    code = main(["rig", "--virtual", "--ticks", "25", "--log", str(tmp_path / "run"), "--no-fsync"])
    summary = _summary(capsys)
    assert code == 0 and summary["status"] == "completed"
    assert summary["ticks"] == 25 and summary["records_logged"] == 25
    assert summary["final_valve_state"]["vented"] and summary["controller_traces"] == 1
    meta, records = read_log(tmp_path / "run")
    assert meta["status"] == "completed" and meta["policy"]["controller"] == "kinematics"
    assert meta["rig_config"]["envelope_mm"] == [-60.0, 60.0, -60.0, 60.0]
    assert meta["calibration_source"].startswith("virtual rig") and len(records) == 25


def test_rig_refuses_a_log_folder_that_holds_a_run(fast_plant, tmp_path, capsys):
    folder = tmp_path / "run"
    assert main(["rig", "--virtual", "--ticks", "10", "--log", str(folder), "--no-fsync"]) == 0
    capsys.readouterr()
    assert main(["rig", "--virtual", "--ticks", "7", "--log", str(folder), "--no-fsync"]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and str(folder) in err and len(err.strip().splitlines()) == 1
    meta, records = read_log(folder)  # the first run alone, never mixed with the second
    assert meta["ticks"] == meta["records"] == 10 and [r["tick"] for r in records] == list(range(10))


def test_rig_default_log_folders_never_mix_within_one_second(fast_plant, tmp_path, monkeypatch, capsys):
    import datetime

    class FrozenDatetime(datetime.datetime):
        @classmethod
        def now(cls, tz=None):
            return datetime.datetime(2025, 1, 2, 3, 4, 5, tzinfo=tz)

    monkeypatch.setattr(session.datetime, "datetime", FrozenDatetime)
    monkeypatch.chdir(tmp_path)
    dirs = []
    for ticks in (6, 9):
        assert main(["rig", "--virtual", "--ticks", str(ticks), "--no-fsync"]) == 0
        dirs.append(_summary(capsys)["log_dir"])
    assert dirs[0] != dirs[1] and all("20250102T030405Z" in d for d in dirs)
    for d, ticks in zip(dirs, (6, 9), strict=True):
        meta, records = read_log(tmp_path / d)
        assert meta["records"] == ticks and [r["tick"] for r in records] == list(range(ticks))


def test_rig_virtual_fault_injection_run(fast_plant, tmp_path, capsys):
    code = main(["rig", "--virtual", "--ticks", "80", "--fault-rate", "0.1", "--seed", "2",
                 "--log", str(tmp_path / "faults"), "--no-fsync"])
    summary = _summary(capsys)
    assert code in (0, 3)
    assert summary["faults_injected_total"] >= 5
    assert summary["faults_detected_total"] == summary["faults_injected_total"]
    assert summary["faults_handled"] == summary["faults_detected_total"]
    assert summary["records_logged"] == summary["ticks"]
    assert summary["final_valve_state"]["vented"]


def test_rig_virtual_tracker_reset_vents_and_stops_at_once(fast_plant, tmp_path, capsys):
    """The issue's command: jaxsoft rig --virtual --ticks 300 --fault-rate 0.05 --fault-kinds reset --hold-ticks 50"""
    code = main(["rig", "--virtual", "--ticks", "300", "--fault-rate", "0.05", "--fault-kinds", "reset",
                 "--hold-ticks", "50", "--log", str(tmp_path / "reset"), "--no-fsync"])
    summary = _summary(capsys)
    assert code == 3 and summary["status"] == "safety_stop" and "tracker reset" in summary["reason"]
    assert summary["faults_injected"] == {"tracker.reset": 1} and summary["faults_detected"] == {"tracker_reset": 1}
    _, records = read_log(tmp_path / "reset")
    assert [r["tick"] for r in records if r["faults"]] == [records[-1]["tick"]]  # stopped on the reset's tick
    assert summary["ticks"] == summary["records_logged"] == len(records) < 300
    assert summary["host_vent_acknowledged"] and summary["final_valve_state"]["vented"]


def test_rig_virtual_unplugged_valve_board_exits_3_and_watchdog_vents(fast_plant, tmp_path, capsys):
    code = main(["rig", "--virtual", "--ticks", "30", "--unplug", "valve", "--unplug-at", "8",
                 "--log", str(tmp_path / "unplug"), "--no-fsync"])
    summary = _summary(capsys)
    assert code == 3 and summary["status"] == "safety_stop"
    assert not summary["host_vent_acknowledged"]
    assert summary["final_valve_state"]["vented"] and summary["final_valve_state"]["watchdog_vents"] == 1


def test_rig_virtual_collect_mode_with_calibration_routine(fast_plant, tmp_path, capsys):
    from jaxsoft import load_dataset

    code = main(["rig", "--virtual", "--mode", "collect", "--ticks", "40", "--calibrate",
                 "--log", str(tmp_path / "data"), "--no-fsync"])
    summary = _summary(capsys)
    assert code == 0 and len(summary["datasets"]) == 1
    data = load_dataset(summary["datasets"][0])
    assert data.n_samples == 39 and data.metadata["complete"] and data.metadata["robot"] == "alpha0"
    assert (tmp_path / "data" / "calibration.json").is_file()


@pytest.mark.parametrize("argv,message", [
    (["--virtual", "--fault-rate", "2"], "--fault-rate"),
    (["--virtual", "--controller", "hybrid"], "needs --checkpoint"),
    (["--ticks", "5"], "--tracker-port"),
    (["--virtual", "--fault-kinds", "gremlins"], "unknown"),
    (["--virtual", "--trajectory", "zigzag", "--ticks", "3"], "unknown trajectory"),
    (["--virtual", "--robot", "gamma9", "--ticks", "3"], "unknown robot"),
    (["--virtual", "--unplug", "valve", "--unplug-at", "-1"], "--unplug-at must be >= 0"),
    (["--virtual", "--envelope", "10,0,-5,5"], "--envelope"),
    (["--virtual", "--envelope", "1,2,3"], "--envelope"),
    (["--virtual", "--envelope-off-plane", "-1"], "--envelope-off-plane"),
])
def test_rig_user_errors_exit_2(fast_plant, tmp_path, capsys, argv, message):
    assert main(["rig", *argv, "--log", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.slow  # about 10 s on a loaded 2-core machine: the hybrid and its probe compile
def test_rig_virtual_hybrid_from_checkpoint_logs_each_controllers_action(fast_plant, tmp_path, capsys):
    import jax

    from jaxsoft import LSTMConfig, init_lstm_params, save_checkpoint

    config = LSTMConfig(layers=1, window=3, hidden=8)
    ckpt = save_checkpoint(tmp_path / "lstm.ckpt", config, init_lstm_params(config, jax.random.PRNGKey(0)))
    code = main(["rig", "--virtual", "--controller", "hybrid", "--checkpoint", str(ckpt), "--w", "0.5",
                 "--ticks", "12", "--log", str(tmp_path / "hyb"), "--no-fsync"])
    summary = _summary(capsys)
    assert code == 0 and summary["controller_traces"] == 1
    meta, records = read_log(tmp_path / "hyb")
    assert meta["policy"]["controller"] == "hybrid" and meta["policy"]["w"] == 0.5
    assert meta["policy"]["lstm_config"]["hidden"] == 8
    for r in records[1:]:
        parts = r["controllers"]
        blend = 0.5 * np.asarray(parts["kinematics"]) + 0.5 * np.asarray(parts["lstm"])
        np.testing.assert_allclose(r["proposed_action"], np.clip(blend, -1, 1), atol=1e-5)


@pytest.mark.parametrize("extra,message", [
    ([], "--calibration FILE or --calibrate"),
    (["--calibration", "nowhere.json"], "nowhere.json"),
    (["--calibrate", "--rom", "missing.rom"], "missing.rom"),
])
def test_real_rig_user_errors_fail_before_any_device_or_log(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "marker.rom").write_bytes(b"NDI\x00" + bytes(60))
    code = main(["rig", "--tracker-port", "/dev/nonexistent-tracker", "--valve-port", "/dev/nonexistent-valves",
                 "--rom", "marker.rom", *extra, "--log", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()  # nothing was opened, so no run folder either


def test_rig_missing_checkpoint_is_a_user_error(fast_plant, tmp_path, capsys):
    code = main(["rig", "--virtual", "--controller", "lstm", "--checkpoint", str(tmp_path / "nope"),
                 "--ticks", "3", "--log", str(tmp_path / "x")])
    assert code == 2 and "cannot read checkpoint" in capsys.readouterr().err


def test_real_rig_path_over_pty_pairs(tmp_path):
    """The serial code path (pyserial on OS pseudo-terminals, real time) against the simulated devices."""
    import jax

    from hw_bridge import RealClock
    from hw_bridge.session import SessionConfig, run_session
    from hw_bridge.virtual import SimulatedPolaris, SimulatedValveBoard, VirtualRobot, make_rom, serve_pty

    clock = RealClock()
    robot = VirtualRobot(LinearTestPlant(), (jnp.array([30.0, 25.0]), jnp.zeros(2)), jax.random.PRNGKey(0),
                         settle_s=0.02, now_s=clock.now())
    polaris = SimulatedPolaris(robot.position, clock)
    board = SimulatedValveBoard(robot, clock)
    rom = tmp_path / "marker.rom"
    rom.write_bytes(make_rom(0))
    polaris.true_calibration.save(tmp_path / "cal.json")
    tracker_path, stop_tracker = serve_pty(polaris, name="polaris")
    valve_path, stop_valve = serve_pty(board, name="valves")
    try:
        summary = run_session(SessionConfig(
            virtual=False, tracker_port=tracker_path, valve_port=valve_path, roms=(str(rom),),
            calibration_file=str(tmp_path / "cal.json"), tracker_reset=False, ticks=8, rate_hz=10.0,
            max_delta=2.0, log_dir=str(tmp_path / "pty"), fsync=False))
    finally:
        stop_tracker()
        stop_valve()
    assert summary["status"] == "completed", summary["reason"]
    assert summary["records_logged"] == 8 and summary["host_vent_acknowledged"]
    assert board.vented and board.set_frames == 8 and polaris.commands[-1] == "TSTOP:"
    _, records = read_log(tmp_path / "pty")
    assert all(r["ack_ok"] and r["position_mm"] is not None for r in records)


def test_run_session_refuses_an_unwritable_log_folder_before_anything(fast_plant, tmp_path):
    """The library call too: a log folder under a file or on /proc is a LogDirectoryError that says what is
    wrong and what to give, before any controller is built or device opened; nothing is left behind."""
    from hw_bridge import LogDirectoryError
    from hw_bridge.session import SessionConfig, run_session

    a_file = tmp_path / "plain"
    a_file.write_text("x")
    cases = {str(a_file / "run"): "is a file, not a folder; give a path in a folder"}
    if os.path.isdir("/proc"):
        cases["/proc/x"] = "cannot write in /proc"
    for log_dir, message in cases.items():
        with pytest.raises(LogDirectoryError, match="give a") as info:
            run_session(SessionConfig(virtual=True, ticks=3, log_dir=log_dir))
        assert message in str(info.value) and log_dir in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain"]
