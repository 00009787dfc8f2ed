"""The valve-board firmware's safety logic (plain C), compiled with the system C compiler and run.

Also replays the same byte stream through the C code and the Python simulated board and checks
that they answer byte for byte the same, so the virtual rig behaves as the firmware does.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hw_bridge import VirtualClock
from hw_bridge.valve import CMD_CONFIG, CMD_SET, CMD_VENT, encode_command
from hw_bridge.virtual import SimulatedValveBoard

FIRMWARE = Path(__file__).resolve().parents[2] / "hw_bridge" / "firmware"
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")

# CI sets HW_BRIDGE_REQUIRE_CC=1 so that a missing compiler fails instead of skipping.
if CC is None and os.environ.get("HW_BRIDGE_REQUIRE_CC") == "1":
    raise RuntimeError("HW_BRIDGE_REQUIRE_CC=1 but no C compiler (cc/gcc) on PATH or in $CC")
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler (cc/gcc) on PATH")


@pytest.fixture(scope="module")
def firmware_test_binary(tmp_path_factory):
    out = tmp_path_factory.mktemp("firmware") / "test_valve_safety"
    cmd = [CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1",
           str(FIRMWARE / "valve_safety.c"), str(FIRMWARE / "test_valve_safety.c"), "-o", str(out)]
    build = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=60)
    assert build.returncode == 0, build.stderr
    return out


def test_firmware_unit_tests_pass(firmware_test_binary):
    run = subprocess.run([str(firmware_test_binary)], check=False, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stdout
    assert run.stdout.strip() == "OK all checks passed"


def _stream(seed: int) -> list[tuple[int, bytes]]:
    """(time ms, bytes) events: valid frames, corrupted frames, garbage, and silent gaps."""
    rng = np.random.default_rng(seed)
    events = [(0, encode_command(CMD_CONFIG, 1, (200, 0, 0, 0)))]
    t = 0
    for seq in range(2, 60):
        t += int(rng.choice([50, 200, 650]))  # 650 ms > 3 x 200 ms: the watchdog must act
        kind = int(rng.choice([CMD_SET, CMD_SET, CMD_SET, CMD_VENT]))
        frame = bytearray(encode_command(kind, seq % 256, tuple(int(v) for v in rng.integers(0, 700, 4))))
        r = rng.random()
        if r < 0.15:
            frame[int(rng.integers(2, 14))] ^= 0x10
        elif r < 0.25:
            frame = bytearray(rng.integers(0, 256, int(rng.integers(1, 6)), dtype=np.uint8)) + frame
        elif r < 0.3:
            frame = bytearray()  # silence: a poll only
        events.append((t, bytes(frame)))
    return events


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_python_board_matches_firmware_byte_for_byte(firmware_test_binary, seed):
    events = _stream(seed)
    lines = "".join(f"{t} {data.hex() if data else '-'}\n" for t, data in events)
    run = subprocess.run([str(firmware_test_binary), "replay"], check=False, input=lines, capture_output=True,
                         text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    c_lines = run.stdout.strip().splitlines()
    assert len(c_lines) == len(events)

    clock = VirtualClock(0.0)
    board = SimulatedValveBoard(None, clock)
    watchdog_vents = 0
    for (t_ms, data), c_line in zip(events, c_lines):
        clock.sleep_until(t_ms / 1000.0)
        replies = board.receive(data, clock.now(), board.baud) if data else []
        if not data:
            board.poll()
        watchdog_vents = board.watchdog_vents
        py_replies = " ".join(payload.hex() for _, payload, _ in replies) or "-"
        py_line = f"{py_replies} | " + " ".join(str(v) for v in board.applied_mbar)
        assert py_line == c_line.strip(), f"t={t_ms} ms, input {data.hex()}"
    assert watchdog_vents >= 1  # the stream exercised the watchdog


_ARDUINO_MOCK = r"""
// Minimal host stand-ins for the Arduino API the sketch uses, to compile and run it on the host.
#include <stdint.h>
#include <stdio.h>
#define OUTPUT 1
static unsigned long mock_now = 0;
static int mock_pwm[16];
static void pinMode(uint8_t, uint8_t) {}
static void analogWrite(uint8_t pin, int value) { mock_pwm[pin] = value; }
static unsigned long millis(void) { return mock_now; }
struct MockSerial {
    const uint8_t *in = nullptr; int n = 0; int pos = 0; int written = 0;
    void begin(unsigned long) {}
    int available() { return n - pos; }
    int read() { return pos < n ? in[pos++] : -1; }
    void write(const uint8_t *, int len) { written += len; }
};
static MockSerial Serial;
"""

_SKETCH_MAIN = r"""
#include <string.h>
int main() {
    setup();
    if (mock_pwm[2] || mock_pwm[3] || mock_pwm[5] || mock_pwm[6]) return 10;   /* vented at boot */
    static const uint8_t frame[] = {FRAME};
    Serial.in = frame; Serial.n = sizeof(frame);
    mock_now = 10; loop();
    if (Serial.written != VS_ACK_LEN) return 11;                               /* acknowledged */
    if (mock_pwm[2] != 255 || mock_pwm[5] != 127) return 12;                   /* 500 -> 255, 250 -> 127 */
    mock_now = 10 + 3 * VS_DEFAULT_PERIOD_MS + 1; loop();
    if (mock_pwm[2] || mock_pwm[5]) return 13;                                 /* watchdog vented */
    printf("sketch OK\n");
    return 0;
}
"""


def test_arduino_sketch_compiles_and_runs_against_a_mock_core(tmp_path):
    cxx = shutil.which("c++") or shutil.which("g++")
    if cxx is None:
        if os.environ.get("HW_BRIDGE_REQUIRE_CC") == "1":
            raise RuntimeError("HW_BRIDGE_REQUIRE_CC=1 but no C++ compiler (c++/g++) for the sketch")
        pytest.skip("no C++ compiler for the sketch")
    frame = encode_command(CMD_SET, 1, (500, 0, 250, 0))  # chamber 0 -> pin 2, chamber 2 -> pin 5
    (tmp_path / "Arduino.h").write_text(_ARDUINO_MOCK)
    (tmp_path / "main.cpp").write_text(
        '#include "Arduino.h"\n#include "valve_board.ino"\n'
        + _SKETCH_MAIN.replace("FRAME", ", ".join(str(b) for b in frame)))
    obj = tmp_path / "valve_safety.o"
    subprocess.run([CC, "-std=c99", "-c", str(FIRMWARE / "valve_safety.c"), "-o", str(obj)], check=True, timeout=60)
    exe = tmp_path / "sketch"
    build = subprocess.run([cxx, "-std=c++11", "-Wall", "-Werror", "-Wno-unused-function",
                            "-I", str(FIRMWARE), "-I", str(FIRMWARE / "valve_board"), "-I", str(tmp_path),
                            str(tmp_path / "main.cpp"), str(obj), "-o", str(exe)],
                           check=False, capture_output=True, text=True, timeout=60)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], check=False, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0 and run.stdout.strip() == "sketch OK", (run.returncode, run.stdout)


def _replay_both(binary, events):
    lines = "".join(f"{t} {data.hex() if data else '-'}\n" for t, data in events)
    run = subprocess.run([str(binary), "replay"], check=False, input=lines, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    clock = VirtualClock(0.0)
    board = SimulatedValveBoard(None, clock)
    py = []
    for t_ms, data in events:
        clock.sleep_until(t_ms / 1000.0)
        replies = board.receive(data, clock.now(), board.baud) if data else []
        if not data:
            board.poll()
        text = " ".join(payload.hex() for _, payload, _ in replies) or "-"
        py.append(f"{text} | " + " ".join(str(v) for v in board.applied_mbar))
    return [line.strip() for line in run.stdout.strip().splitlines()], py


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.integers(0, 1500), st.one_of(
    st.binary(max_size=30),
    st.builds(lambda k, s, v: encode_command(k, s, v), st.sampled_from([CMD_SET, CMD_VENT, CMD_CONFIG]),
              st.integers(0, 255), st.lists(st.integers(0, 0xFFFF), min_size=4, max_size=4)),
)), min_size=1, max_size=25))
def test_fuzz_python_board_matches_firmware(firmware_test_binary, steps):
    t, events = 0, []
    for dt, data in steps:
        t += dt
        events.append((t, data))
    c_lines, py_lines = _replay_both(firmware_test_binary, events)
    assert c_lines == py_lines
