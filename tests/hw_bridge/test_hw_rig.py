"""The rig loop on the virtual rig (a fast stand-in plant): safety, faults, logging, datasets."""

from __future__ import annotations

import itertools
import json

import jax.numpy as jnp
import numpy as np
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from hw_bridge import CollectPolicy, NDIClient, PlaneCalibration, RigConfig, RunLog, TrackingPolicy, run_rig
from hw_bridge._calibration import calibration_from_poses, run_calibration
from hw_bridge._errors import CalibrationError, LogDirectoryError
from hw_bridge.rig import DatasetRecorder, dataset_from_log, read_log, sanitize_action, tracking_error
from hw_bridge.valve import action_to_pressures
from hw_bridge.virtual import (
    TRACKER_FAULTS,
    VALVE_FAULTS,
    LinearTestPlant,
    SimulatedPolaris,
    VirtualRig,
    serve_pty,
)

GAIN = np.array([30.0, 25.0])  # mm per unit action of the stand-in plant


def make_rig(*, fault_rate=0.0, kinds=TRACKER_FAULTS, unplug=None, seed=0, offset=(0.0, 0.0)):
    rig = VirtualRig(LinearTestPlant(), (jnp.asarray(GAIN), jnp.asarray(offset)), seed=seed,
                     fault_rate=fault_rate, fault_kinds=kinds, late_s=0.5, unplug=unplug)
    tracker, valves = rig.connect(tracker_timeout_s=0.1, valve_timeout_s=0.05)
    return rig, tracker, valves


def circle(n=40, radius=15.0):
    t = np.linspace(0, 2 * np.pi, n)
    return np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1)


def inverse_controller(obs, target):
    """The exact inverse of the stand-in plant: the ideal tracking controller."""
    return np.clip(np.asarray(target) / GAIN, -1, 1)


def run(rig, tracker, valves, tmp_path, *, ticks=40, controller=inverse_controller, config=None, **kw):
    log = RunLog(tmp_path / "log", {"test": True}, fsync=False)
    policy = TrackingPolicy(controller, circle(ticks))
    return run_rig(tracker, valves, policy, ticks=ticks, calibration=rig.true_calibration,
                   config=config or RigConfig(max_delta=2.0), clock=rig.clock, log=log, **kw)


def test_nominal_run_tracks_logs_and_vents(tmp_path):
    rig, tracker, valves = make_rig()
    result = run(rig, tracker, valves, tmp_path)
    assert result.status == "completed" and result.ticks == 40 and result.records == 40
    assert result.vented and result.final_valve_mbar == [0, 0, 0, 0] and rig.board.vented
    meta, records = read_log(tmp_path / "log")
    assert meta["status"] == "completed" and meta["records"] == 40 and "versions" in meta
    assert [r["tick"] for r in records] == list(range(40))
    frames = [r["frame_number"] for r in records]
    assert all(b > a for a, b in itertools.pairwise(frames))  # 60 Hz frame numbers advance
    assert frames[1] - frames[0] == pytest.approx(60 / 3.3, abs=1)
    for key in ("t_s", "raw_mm", "position_mm", "target_mm", "proposed_action", "action",
                "setpoints_mbar", "applied_mbar", "ack_ok", "lateness_s", "faults"):
        assert key in records[5], key
    # the ideal controller on a 0.25 mm-noise plant: error at the noise level (1 mbar quantisation)
    err = tracking_error(records)
    assert err.mean() < 0.6 and err.max() < 1.5
    assert rig.polaris.commands[-1] == "TSTOP:"
    # the robot-plane position is the tracker position mapped back exactly
    r = records[7]
    np.testing.assert_allclose(rig.true_calibration.to_robot(r["raw_mm"]), r["position_mm"], atol=1e-9)


@pytest.mark.parametrize("mode", ["TX", "BX"])
def test_fault_injection_every_fault_detected_and_handled(tmp_path, mode):
    kinds = tuple(sorted(set(TRACKER_FAULTS) | set(VALVE_FAULTS)))
    rig, tracker, valves = make_rig(fault_rate=0.15, kinds=kinds, seed=3)
    result = run(rig, tracker, valves, tmp_path, ticks=120, config=RigConfig(max_delta=2.0, tracker_mode=mode))
    injected = dict(rig.faults.counts)
    assert sum(injected.values()) >= 20
    _, records = read_log(tmp_path / "log")
    assert result.status == "completed", result.reason
    assert len(records) == 120 and result.vented and rig.board.vented
    tracker_detected = sum(1 for r in records for f in r["faults"] if not f.startswith("valve"))
    valve_detected = sum(1 for r in records for f in r["faults"] if f == "valve_bad_ack")
    assert tracker_detected == sum(v for k, v in injected.items() if k.startswith("tracker."))
    assert valve_detected == sum(v for k, v in injected.items() if k.startswith("valve."))
    assert result.faults_handled == tracker_detected + valve_detected
    held = [r for r in records if r.get("held")]
    assert held and all(r["position_mm"] is None for r in held)
    for r in records:  # nothing unsafe ever left the host
        assert all(0 <= v <= 500 for v in r["setpoints_mbar"])
    assert all(0 <= v <= 500 for _, mbar in rig.board.history for v in mbar)


def test_missing_marker_holds_last_action_then_vents_and_stops(tmp_path):
    rig, tracker, valves = make_rig(kinds=("missing_marker",))

    def lose_marker_after_tick_5(record):
        if record["tick"] == 5:
            rig.faults.rate = 1.0

    result = run(rig, tracker, valves, tmp_path, ticks=30, on_tick=lose_marker_after_tick_5,
                 config=RigConfig(hold_ticks=3, max_delta=2.0))
    assert result.status == "safety_stop"
    assert "no usable marker position for 4 ticks" in result.reason and "vented" in result.reason
    _, records = read_log(tmp_path / "log")
    assert len(records) == 10 and records[-1]["tick"] == 9 and "stop" in records[-1]
    for r in records[6:9]:  # held: the tick-5 action re-sent
        assert r["held"] and r["setpoints_mbar"] == records[5]["setpoints_mbar"]
    assert result.vented and rig.board.vented and any(records[5]["setpoints_mbar"])


def test_missed_acks_vent_and_stop(tmp_path):
    rig, tracker, valves = make_rig(fault_rate=1.0, kinds=("late",))
    rig.faults.kinds = ("late",)  # valve ACKs late every time; tracker too
    result = run(rig, tracker, valves, tmp_path, ticks=10, config=RigConfig(max_missed_acks=2, max_delta=2.0))
    assert result.status == "safety_stop" and "no valid valve ACK for 2 ticks" in result.reason
    assert result.vented and rig.board.vented


@pytest.mark.parametrize("mode", ["TX", "BX"])
def test_tracker_reset_mid_run_is_recognised_and_vents_at_once(tmp_path, mode):
    """The tracker answers RESET at 9600 baud while the host listens at 115200: the host sees garbage, probes
    at 9600, recognises the reset and vents at once, long before the hold limit (50 ticks) would stop it."""
    rig, tracker, valves = make_rig(fault_rate=0.05, kinds=("reset",), seed=4)
    result = run(rig, tracker, valves, tmp_path, ticks=300, config=RigConfig(hold_ticks=50, max_delta=2.0,
                                                                               tracker_mode=mode))
    _, records = read_log(tmp_path / "log")
    reset_ticks = [r["tick"] for r in records if r["faults"]]
    assert rig.faults.counts == {"tracker.reset": 1}
    assert result.status == "safety_stop" and "tracker reset at tick" in result.reason and "vented" in result.reason
    assert reset_ticks == [records[-1]["tick"]] and records[-1]["faults"] == ["tracker_reset"]
    assert 0 < result.ticks == len(records) < 300 and result.faults == {"tracker_reset": 1}
    assert result.vented and rig.board.vented and not tracker.tracking
    assert rig.polaris.baud == 9600 and "TSTOP" not in rig.polaris.commands[-1]


def test_reset_recognised_on_its_own_tick_when_its_garbage_holds_a_cr(tmp_path):
    """The garbled RESET can contain a CR: the host reads a short bad 'reply' while the rest of the garbage is
    still arriving; the probe at 9600 baud must wait for the line to go quiet, not read that garbage."""
    rig, tracker, valves = make_rig(kinds=("reset",))

    class GarbageWithCR:  # what the tracker port makes of bytes sent at another baud rate
        def integers(self, low, high, size, dtype):
            return np.resize(np.array([0x80, 0x0D, 0xF0, 0x00, 0xE0], dtype=dtype), size)

    rig.tracker_port._rng = GarbageWithCR()

    def reset_at_tick_3(record):
        rig.faults.rate = 1.0 if record["tick"] == 2 else 0.0

    result = run(rig, tracker, valves, tmp_path, ticks=30, on_tick=reset_at_tick_3,
                 config=RigConfig(hold_ticks=10, max_delta=2.0))
    _, records = read_log(tmp_path / "log")
    assert result.status == "safety_stop" and "tracker reset at tick 3" in result.reason
    assert len(records) == 4 and records[3]["faults"] == ["tracker_reset"]
    assert result.faults == {"tracker_reset": 1} and rig.faults.counts == {"tracker.reset": 1}


def test_reset_probe_after_a_burst_of_lost_replies(tmp_path):
    """A reset whose RESET reply is lost altogether (no garbage to see): after ``reset_probe_after`` silent
    ticks in a row the host probes at 9600 baud and stops, instead of waiting for the hold limit."""
    rig, tracker, valves = make_rig()

    def reset_silently(record):
        if record["tick"] == 4:
            rig.polaris._power_on()  # back at 9600 baud, nothing sent

    result = run(rig, tracker, valves, tmp_path, ticks=60, on_tick=reset_silently,
                 config=RigConfig(hold_ticks=50, max_delta=2.0, reset_probe_after=2))
    _, records = read_log(tmp_path / "log")
    assert result.status == "safety_stop" and "tracker reset at tick 6" in result.reason
    assert records[5]["faults"] == ["tracker_NDITimeoutError"] and records[6]["faults"] == ["tracker_reset"]
    assert len(records) == 7 and result.vented


@pytest.mark.parametrize("mode", ["TX", "BX"])
def test_late_replies_of_a_healthy_tracker_are_never_taken_for_a_reset(tmp_path, mode):
    """Every tracking reply 0.5 s late: the host probes at 9600 baud again and again, and the late replies
    (sent at 115200 baud) that arrive during a probe must not pass for a reset tracker's answer."""
    rig, tracker, valves = make_rig(fault_rate=1.0, kinds=("late",))
    rig.board.faults = None  # the tracker's replies only
    result = run(rig, tracker, valves, tmp_path, ticks=40, config=RigConfig(hold_ticks=25, max_delta=2.0,
                                                                              tracker_mode=mode))
    assert result.status == "safety_stop" and "no usable marker position for 26 ticks" in result.reason
    assert "tracker_reset" not in result.faults and rig.polaris.baud == 115200


def test_a_healthy_tracker_survives_a_reset_probe():
    _rig, tracker, _ = make_rig()
    assert tracker.probe_reset() is False
    assert tracker.port.baudrate == 115200 and tracker.tracking
    assert tracker.read_frame("TX").tool(1).status == "VALID"


def test_tracker_unplugged_vents(tmp_path):
    rig, tracker, valves = make_rig(unplug=("tracker", 6))
    result = run(rig, tracker, valves, tmp_path, ticks=20)
    assert result.status == "safety_stop" and "serial error" in result.reason
    assert result.ticks == 7 and result.vented and rig.board.vented
    _, records = read_log(tmp_path / "log")
    assert len(records) == 7 and records[-1]["faults"] == ["serial_error"]


@pytest.mark.parametrize("unplug", [("valve", -1), ("tracker", -3), ("valve", 2.5)])
def test_unplug_count_must_be_a_non_negative_integer(unplug):
    with pytest.raises(ValueError, match="unplug"):
        make_rig(unplug=unplug)


def test_valve_board_unplugged_firmware_watchdog_vents(tmp_path):
    rig, tracker, valves = make_rig(unplug=("valve", 5))
    result = run(rig, tracker, valves, tmp_path, ticks=20)
    assert result.status == "safety_stop" and not result.vented
    assert "VENT NOT ACKNOWLEDGED" in result.reason and "watchdog" in result.reason
    assert not rig.board.vented  # still pressurised right after the unplug ...
    state = rig.final_valve_state(settle_s=1.0)  # ... until 3 silent periods have passed
    assert state["vented"] and state["watchdog_vents"] == 1


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_ctrl_c_and_exceptions_vent_before_reraising(tmp_path, exc):
    rig, tracker, valves = make_rig()

    def controller(obs, target):
        if controller.calls == 4:
            raise exc("stop")
        controller.calls += 1
        return inverse_controller(obs, target)

    controller.calls = 0
    with pytest.raises(exc):
        run(rig, tracker, valves, tmp_path, ticks=20, controller=controller)
    assert rig.board.vented and rig.board.vent_frames >= 2
    meta, records = read_log(tmp_path / "log")
    assert meta["status"] == ("interrupted" if exc is KeyboardInterrupt else "error")
    assert meta["vented"] and len(records) == 5 and "stop" in records[-1]


@pytest.mark.parametrize("glitch,fault", [
    ((0.0, 0.0, 3000.0), "outside_tracker_volume"),  # a reflection 3 m off: behind the tracker
    ((0.0, 0.0, -2000.0), "outside_tracker_volume"),  # 3.4 m away: beyond the far end of the volume
    ((150.0, 0.0, 0.0), "outside_envelope"),  # in the tracker's volume, 150 mm off in the robot plane
    ((0.0, 0.0, 80.0), "outside_envelope"),  # 80 mm out of the robot plane
])
def test_positions_outside_the_volume_or_the_envelope_are_held_ticks(tmp_path, glitch, fault):
    """A finite, VALID position that cannot be the robot's tip (outside the tracker's measurement volume or
    the rig's working envelope) is rejected: a held tick, logged with the rejected position; the run goes on."""
    rig, tracker, valves = make_rig()
    true_offset = rig.polaris.offset_mm.copy()
    shift = rig.polaris.rotation @ np.array(glitch[:2] + (0.0,)) if fault == "outside_envelope" else 0.0
    off_plane = np.cross(rig.polaris.rotation[:, 0], rig.polaris.rotation[:, 1]) * glitch[2]

    def glitch_at_tick_5(record):
        if record["tick"] == 4:
            rig.polaris.offset_mm = true_offset + (shift + off_plane if fault == "outside_envelope"
                                                   else np.asarray(glitch))
        elif record["tick"] == 5:
            rig.polaris.offset_mm = true_offset

    result = run(rig, tracker, valves, tmp_path, ticks=12, on_tick=glitch_at_tick_5)
    _, records = read_log(tmp_path / "log")
    assert result.status == "completed" and result.faults == {fault: 1} and result.faults_handled == 1
    bad = records[5]
    assert bad["faults"] == [fault] and bad["held"] and bad["position_mm"] is None
    assert bad["setpoints_mbar"] == records[4]["setpoints_mbar"]  # the last safe action, held
    assert "rejected_mm" in bad and all(r["position_mm"] is not None for r in records if r is not bad)


def test_working_envelope_and_tracker_volume_are_configurable_and_checked():
    assert RigConfig(envelope_mm=(-5.0, 5.0, -2.0, 2.0), envelope_off_plane_mm=3.0).envelope_mm == (-5, 5, -2, 2)
    for bad in [{"envelope_mm": (5.0, -5.0, -2.0, 2.0)}, {"envelope_mm": (-5.0, 5.0, 0.0)},
                {"envelope_mm": (-5.0, np.nan, -2.0, 2.0)}, {"envelope_off_plane_mm": 0.0},
                {"tracker_volume_mm": ((-1.0, 1.0), (-1.0, 1.0), (2.0, 1.0))}]:
        with pytest.raises(ValueError, match="envelope|tracker_volume"):
            RigConfig(**bad)


def test_nonfinite_and_out_of_range_actions_never_reach_the_wire(tmp_path):
    rig, tracker, valves = make_rig()
    outputs = iter([[0.2, 0.1], [np.nan, 0.0], [5.0, -5.0], [np.inf, 1.0], [0.9, 0.9]] * 4)
    result = run(rig, tracker, valves, tmp_path, ticks=20, controller=lambda o, t: np.array(next(outputs)),
                 config=RigConfig(max_delta=0.5))
    assert result.status == "completed"
    _, records = read_log(tmp_path / "log")
    assert result.faults["controller_nonfinite"] == 8
    assert records[1]["setpoints_mbar"] == records[0]["setpoints_mbar"]  # NaN -> last safe action
    assert "rate_limited" in records[2]["sanitize"] and "clipped" in records[2]["sanitize"]
    actions = np.array([r["action"] for r in records])
    assert np.all(np.abs(np.diff(actions, axis=0)) <= 0.5 + 1e-9) and np.all(np.abs(actions) <= 1)
    assert all(0 <= v <= 500 for _, mbar in rig.board.history for v in mbar)


def test_sanitize_action_units():
    last = np.array([0.5, -0.5])
    a, notes = sanitize_action([np.nan, 0], last, 0.2)
    np.testing.assert_array_equal(a, last)
    assert notes == ["nonfinite"]
    a, notes = sanitize_action([3.0, -0.55], last, 0.2)
    np.testing.assert_allclose(a, [0.7, -0.55])
    assert notes == ["clipped", "rate_limited"]


def test_dataset_from_log_segments_follow_the_convention():
    def rec(tick, pos, applied, ok=True):
        return {"tick": tick, "position_mm": pos, "applied_action": applied, "ack_ok": ok}

    records = [rec(0, [0, 0], [0.1, 0]), rec(1, [1, 0], [0.2, 0]), rec(2, [2, 0], [0.3, 0]),
               rec(3, None, [0.3, 0]), rec(4, [4, 0], [0.5, 0]), rec(5, [5, 0], [0.6, 0], ok=False),
               rec(6, [6, 0], [0.7, 0]), rec(7, [7, 0], [0.8, 0])]
    segments = dataset_from_log(records)
    assert len(segments) == 3
    (a0, p0), (a1, p1), (a2, p2) = segments
    np.testing.assert_allclose(p0[:, 0], [0, 1, 2])
    np.testing.assert_allclose(a0[:, 0], [0.1, 0.2])
    np.testing.assert_allclose(p1[:, 0], [4, 5])
    np.testing.assert_allclose(a1[:, 0], [0.5])
    np.testing.assert_allclose(p2[:, 0], [6, 7])
    np.testing.assert_allclose(a2[:, 0], [0.7])


def test_torn_last_log_line_is_skipped(tmp_path):
    log = RunLog(tmp_path, {"x": 1}, fsync=False)
    log.append({"tick": 0, "position_mm": [1.0, 2.0]})
    log.append({"tick": 1, "position_mm": [float("nan"), 2.0]})  # stored as a string, never NaN JSON
    log.close({"status": "completed"})
    with open(tmp_path / "ticks.jsonl", "a") as fh:
        fh.write('{"tick": 2, "posi')
    meta, records = read_log(tmp_path)
    assert [r["tick"] for r in records] == [0, 1] and records[1]["position_mm"][0] == "nan"
    assert meta["status"] == "completed"


def test_collect_mode_writes_loadable_datasets_even_when_cut_off(tmp_path):
    from jaxsoft import load_dataset

    rig, tracker, valves = make_rig(kinds=("missing_marker",))
    actions = np.clip(np.cumsum(np.random.default_rng(0).uniform(-0.1, 0.1, (60, 2)), axis=0), -1, 1)
    recorder = DatasetRecorder(tmp_path / "data", robot="test", period_s=RigConfig().period_s, flush_every=5)

    def on_tick(record):
        recorder(record)
        rig.faults.rate = 1.0 if record["tick"] in (19, 20) else 0.0  # two missing frames: a gap
        if record["tick"] == 47:
            raise KeyboardInterrupt  # cut off; the recorder is never closed

    with pytest.raises(KeyboardInterrupt):
        run_rig(tracker, valves, CollectPolicy(actions), ticks=60, calibration=rig.true_calibration,
                config=RigConfig(max_delta=2.0), clock=rig.clock, on_tick=on_tick)
    first = load_dataset(tmp_path / "data" / "dataset_000.npz")
    assert first.n_samples == 19 and first.metadata["complete"] and first.metadata["source"] == "rig"
    np.testing.assert_allclose(first.actions, np.round(actions[:19] * 500) / 500, atol=1e-9)
    second = load_dataset(tmp_path / "data" / "dataset_001.npz")  # the flushed prefix of the cut-off part
    assert second.n_samples == 25 and not second.metadata["complete"]
    # the positions are those the robot really produced for the applied actions (noise 0.25 mm)
    np.testing.assert_allclose(first.positions[1:], first.actions * GAIN, atol=1.5)


def test_calibration_routine_recovers_the_tracker_transform(tmp_path):
    rig, tracker, valves = make_rig()
    valves.configure(RigConfig().period_s)

    def read():
        tool = tracker.read_frame().tool(1)
        return np.asarray(tool.position_mm) if tool.usable else None

    def apply(action):
        valves.set_pressures(action_to_pressures(action))
        rig.clock.sleep(0.3)

    cal = run_calibration(read, apply, amplitude=0.6, frames=8)
    true = rig.true_calibration
    np.testing.assert_allclose(cal.x_axis, true.x_axis, atol=0.02)
    np.testing.assert_allclose(cal.y_axis, true.y_axis, atol=0.02)
    assert cal.residual_mm < 0.5
    point = true.to_tracker([12.0, -7.0])
    np.testing.assert_allclose(cal.to_robot(point), [12.0, -7.0], atol=0.5)
    cal.save(tmp_path / "calibration.json")
    assert PlaneCalibration.load(tmp_path / "calibration.json") == cal


def test_calibration_rejects_degenerate_poses(tmp_path):
    p = np.zeros((3, 3))
    with pytest.raises(CalibrationError, match="span too small"):
        calibration_from_poses(p, p, p, p + [0, 5, 0], p)
    with pytest.raises(CalibrationError, match="degrees apart"):
        calibration_from_poses(p, p + [5, 0, 0], p, p + [5, 0.5, 0], p)
    bad = tmp_path / "cal.json"
    bad.write_text(json.dumps({"origin_mm": [0, 0]}))
    with pytest.raises(CalibrationError):
        PlaneCalibration.load(bad)


def test_pty_pair_speaks_the_same_bytes():
    from hw_bridge import RealClock

    device = SimulatedPolaris(lambda now: np.array([1.0, 2.0]), RealClock(), latency_s=0.0)
    path, stop = serve_pty(device)
    try:
        with serial.Serial(path, 9600, timeout=1.0) as port:
            client = NDIClient(port, timeout_s=1.0)
            assert client.start([b"NDI\x00" + bytes(200)], reset=False) == [1]
            tool = client.read_frame("TX").tool(1)
            np.testing.assert_allclose(tool.position_mm, device.tracker_position(0.0), atol=0.006)
            client.close()
    finally:
        stop()
    assert device.commands[0] == "INIT:" and device.commands[-1] == "TSTOP:"


_json = st.recursive(st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.just(10**400)
                     | st.text(max_size=5),
                     lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=10), children,
                                                                                           max_size=4), max_leaves=12)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(st.sampled_from(["origin_mm", "x_axis", "y_axis", "residual_mm", "other"]), _json))
def test_fuzz_calibration_from_dict_raises_only_calibration_error(data):
    try:
        PlaneCalibration.from_dict(data)
    except CalibrationError:
        pass


def test_deadline_accounting_counts_an_overrun_once_and_reanchors(tmp_path):
    rig, tracker, valves = make_rig()
    period = RigConfig().period_s

    def slow_at_tick_3(obs, target):
        slow_at_tick_3.calls += 1
        if slow_at_tick_3.calls == 4:
            rig.clock.sleep(2.5 * period)  # the controller overruns into the tick after next
        return inverse_controller(obs, target)

    slow_at_tick_3.calls = 0
    result = run(rig, tracker, valves, tmp_path, ticks=8, controller=slow_at_tick_3)
    _, records = read_log(tmp_path / "log")
    assert result.status == "completed"
    assert result.deadline_misses == 1 and records[3]["deadline_missed"]
    assert result.schedule_reanchors == 1
    assert records[4]["lateness_s"] > period and records[5]["lateness_s"] == pytest.approx(0.0, abs=1e-9)
    starts = [r["t_s"] for r in records[4:]]
    np.testing.assert_allclose(np.diff(starts), period, atol=1e-9)  # the new schedule keeps the rate


def test_run_log_refuses_a_folder_that_is_not_empty(tmp_path):
    first = RunLog(tmp_path / "run", {"run": 1}, fsync=False)
    first.append({"tick": 0})
    first.close({"status": "completed"})
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    for existing in (tmp_path / "run", tmp_path / "other"):
        with pytest.raises(LogDirectoryError, match="not empty"):
            RunLog(existing, {"run": 2}, fsync=False)
    meta, records = read_log(tmp_path / "run")  # the first run is untouched
    assert meta["run"] == 1 and records == [{"tick": 0}]


@pytest.mark.parametrize("mode", ["async", "sync", "none"])
def test_run_log_durability_modes(tmp_path, mode):
    log = RunLog(tmp_path, {"x": 1}, fsync=mode)
    for tick in range(25):
        log.append({"tick": tick})
    log.close({"status": "completed"})
    meta, records = read_log(tmp_path)
    assert [r["tick"] for r in records] == list(range(25))
    assert meta["log_fsync"] == mode
    assert log.synced_records == (0 if mode == "none" else 25)
    with pytest.raises(ValueError, match="fsync must be"):
        RunLog(tmp_path / "other", {}, fsync="sometimes")
