"""Valve-board protocol: frames, fuzzing, action <-> pressure mapping, client safety checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hw_bridge import ValveBoardClient, ValveProtocolError, ValveTimeoutError, VirtualClock
from hw_bridge.valve import (
    ACK,
    CMD_CONFIG,
    CMD_SET,
    CMD_VENT,
    FLAG_BOOT,
    FLAG_CLAMPED,
    FLAG_VENTED,
    FLAG_WATCHDOG,
    NAK,
    action_to_pressures,
    decode_ack,
    decode_command,
    encode_ack,
    encode_command,
    pressures_to_action,
)
from hw_bridge.virtual import FaultInjector, SimulatedValveBoard, VirtualPort

_FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@given(st.sampled_from([CMD_SET, CMD_VENT, CMD_CONFIG]), st.integers(0, 255),
       st.lists(st.integers(0, 0xFFFF), min_size=4, max_size=4))
def test_command_round_trip(kind, seq, values):
    raw = encode_command(kind, seq, values)
    assert len(raw) == 14 and raw[:2] == b"\xa5\x5a"
    cmd = decode_command(raw)
    assert (cmd.kind, cmd.seq, list(cmd.values)) == (kind, seq, values)


@given(st.sampled_from([ACK, NAK]), st.integers(0, 255), st.integers(0, 255),
       st.lists(st.integers(0, 500), min_size=4, max_size=4))
def test_ack_round_trip(kind, seq, flags, applied):
    ack = decode_ack(encode_ack(kind, seq, flags, applied))
    assert (ack.kind, ack.seq, ack.flags, list(ack.applied_mbar)) == (kind, seq, flags, applied)
    np.testing.assert_allclose(ack.applied_bar, np.asarray(applied) / 1000.0)


@pytest.mark.parametrize("kind,seq,values", [
    (CMD_SET, 1, (math.inf, 0, 0, 0)),  # was OverflowError
    (CMD_SET, 1, (math.nan, 0, 0, 0)),
    (CMD_SET, 1.0, (0, 0, 0, 0)),  # was TypeError
    (CMD_SET, 1, (1.7, 0, 0, 0)),  # was sent as 1
    (CMD_SET, 1, (np.float64(2.0), 0, 0, 0)),
    (CMD_SET, True, (0, 0, 0, 0)),
    (1.0, 1, (0, 0, 0, 0)),  # a float type code equal to CMD_SET
    (CMD_SET, 256, (0, 0, 0, 0)),
    (CMD_SET, -1, (0, 0, 0, 0)),
    (CMD_SET, 1, (0, 0, 0, 0x10000)),
    (CMD_SET, 1, (0, 0, 0)),
    (CMD_SET, 1, None),
    (CMD_SET, 1, "abcd"),
])
def test_encode_command_rejects_every_bad_field_with_value_error(kind, seq, values):
    with pytest.raises(ValueError, match="kind|seq|values"):
        encode_command(kind, seq, values)


def test_encode_command_accepts_numpy_integers():
    assert encode_command(CMD_SET, np.uint8(5), np.array([1, 2, 3, 500])) == encode_command(CMD_SET, 5, (1, 2, 3, 500))


def test_ack_above_limit_is_a_protocol_error():
    with pytest.raises(ValveProtocolError, match="above the 500 mbar limit"):
        decode_ack(encode_ack(ACK, 1, 0, (0, 501, 0, 0)))


@_FUZZ
@given(st.binary(max_size=40))
def test_fuzz_decoders_random_bytes(raw):
    for decoder in (decode_ack, decode_command):
        try:
            decoder(raw)
        except ValveProtocolError:
            pass


@_FUZZ
@given(st.data())
def test_fuzz_decoders_mutated_frames(data):
    base = bytearray(encode_ack(ACK, 7, FLAG_VENTED, (0, 250, 0, 100)))
    i = data.draw(st.integers(0, len(base) - 1))
    base[i] ^= 1 << data.draw(st.integers(0, 7))  # any single-bit error
    with pytest.raises(ValveProtocolError):
        decode_ack(bytes(base))
    cmd = bytearray(encode_command(CMD_SET, 9, (1, 2, 3, 4)))
    j = data.draw(st.integers(0, len(cmd) - 1))
    cmd[j] ^= 1 << data.draw(st.integers(0, 7))
    with pytest.raises(ValveProtocolError):
        decode_command(bytes(cmd))


def test_action_pressure_mapping_matches_core_plant():
    from jaxsoft import chamber_commands

    rng = np.random.default_rng(3)
    for action in [*rng.uniform(-1, 1, (20, 2)), np.array([1.0, -1.0]), np.zeros(2)]:
        p = action_to_pressures(action)
        np.testing.assert_allclose(p, np.asarray(chamber_commands(np.asarray(action, np.float32))), atol=1e-6)
        assert np.count_nonzero(p[[0, 2]]) <= 1 and np.count_nonzero(p[[1, 3]]) <= 1  # one chamber per pair
        np.testing.assert_allclose(pressures_to_action(p), action, atol=1e-12)
    assert action_to_pressures([1.0, 0.0])[2] == pytest.approx(0.5)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [1.01, 0.0], [0.0, 0.0, 0.0]])
def test_action_to_pressures_rejects_unsafe_actions(bad):
    with pytest.raises(ValueError):
        action_to_pressures(bad)


def _board(**kwargs):
    clock = VirtualClock()
    board = SimulatedValveBoard(None, clock, **kwargs)
    port = VirtualPort(board, clock, baudrate=115200)
    return clock, board, port, ValveBoardClient(port, timeout_s=0.05)


def test_client_set_vent_and_boot_flag():
    _clock, board, _port, client = _board()
    ack = client.set_pressures([0.1, 0.0, 0.0, 0.4999])
    assert ack.applied_mbar == (100, 0, 0, 500)
    assert ack.flags & FLAG_BOOT
    assert board.applied_mbar == [100, 0, 0, 500]
    ack = client.vent()
    assert ack.vented and ack.applied_mbar == (0, 0, 0, 0)
    assert not ack.flags & FLAG_BOOT


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0], [0, 0, 0.51, 0], [-0.01, 0, 0, 0], [0, 0, 0]])
def test_client_never_writes_bad_setpoints(bad):
    _clock, board, port, client = _board()
    with pytest.raises(ValueError):
        client.set_pressures(bad)
    assert port.bytes_written == 0 and board.vented


def test_board_clamps_raw_setpoints_itself():
    _clock, _board_model, port, _client = _board()
    port.write(encode_command(CMD_SET, 3, (65535, 600, 499, 0)))
    ack = decode_ack(port.read(15))
    assert ack.applied_mbar == (500, 500, 499, 0) and ack.flags & FLAG_CLAMPED


def test_watchdog_vents_after_three_periods_and_reports_it():
    clock, board, _port, client = _board()
    client.configure(0.1)
    assert board.period_ms == 100
    client.set_pressures([0.2, 0.0, 0.0, 0.0])
    clock.sleep(0.29)
    assert not board.poll()
    clock.sleep(0.02)
    assert board.poll() and board.vented and board.watchdog_vents == 1
    ack = client.set_pressures([0.2, 0.0, 0.0, 0.0])
    assert ack.flags & FLAG_WATCHDOG


def test_client_retries_once_then_raises():
    clock, board, _port, client = _board(faults=FaultInjector(1.0, ["corrupt_crc"], seed=0))
    with pytest.raises(ValveProtocolError):
        client.set_pressures([0.1, 0.0, 0.0, 0.0])
    assert client.sent_frames == 2 and client.failed_attempts == 2 and client.failed_exchanges == 1
    assert board.applied_mbar == [100, 0, 0, 0]  # applied, but the host could not confirm it
    clock, board, _port, client = _board(faults=FaultInjector(1.0, ["late"], seed=0), late_s=0.2)
    with pytest.raises(ValveTimeoutError):
        client.set_pressures([0.1, 0.0, 0.0, 0.0])
    assert clock.now() == pytest.approx(0.1, abs=2e-3)  # two time-outs of 0.05 s


def test_client_rejects_ack_for_another_sequence_number():
    _clock, board, _port, client = _board()
    stale = encode_ack(ACK, 200, 0, (0, 0, 0, 0))
    real_receive = board.receive
    board.receive = lambda data, now, baud: [(0.0, stale, 115200)]
    with pytest.raises(ValveProtocolError, match="seq 200"):
        client.set_pressures([0.0, 0.0, 0.0, 0.0])
    board.receive = real_receive
    assert client.set_pressures([0.0, 0.1, 0.0, 0.0]).applied_mbar == (0, 100, 0, 0)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.binary(max_size=40), min_size=1, max_size=4))
def test_fuzz_client_on_random_board_bytes(replies):
    """Whatever a (broken) board sends, the client raises only ValveProtocolError, within its time-outs."""
    clock, board, _port, client = _board()
    chunks = iter(replies)
    board.receive = lambda data, now, baud: [(0.0, next(chunks, b""), 115200)]
    t0 = clock.now()
    try:
        client.set_pressures([0.1, 0.0, 0.0, 0.0])
    except ValveProtocolError:
        pass
    assert clock.now() - t0 <= (1 + client.retries) * client.timeout_s + 0.01
