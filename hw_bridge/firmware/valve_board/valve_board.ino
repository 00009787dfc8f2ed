/*
 * Arduino MEGA valve board: four proportional pressure valves (Camozzi K8P), one per chamber,
 * driven from PWM pins through an RC filter and a 0-10 V amplifier (one per valve).
 *
 * All protocol and safety decisions live in valve_safety.c (compiled and unit-tested on the host);
 * this sketch only moves bytes and writes the outputs. Build: copy (or symlink) valve_safety.c and
 * valve_safety.h next to this file, then compile with the Arduino IDE / arduino-cli for
 * arduino:avr:mega.
 */
extern "C" {
#include "valve_safety.h"
}

static const uint8_t VALVE_PINS[VS_CHAMBERS] = {2, 3, 5, 6}; /* chambers 0..3 */
static vs_state_t state;
static uint8_t reply[VS_ACK_LEN];

static void write_outputs(void)
{
    for (uint8_t i = 0; i < VS_CHAMBERS; i++) {
        /* 0..500 mbar -> 0..255 duty: full scale of the valve driver is 0.5 bar. */
        const uint16_t mbar = vs_clamp_mbar(state.applied_mbar[i]);
        analogWrite(VALVE_PINS[i], (uint8_t)(((uint32_t)mbar * 255u) / VS_MAX_MBAR));
    }
}

void setup(void)
{
    /* Vent before anything else: outputs low from the first instructions after reset. */
    for (uint8_t i = 0; i < VS_CHAMBERS; i++) {
        pinMode(VALVE_PINS[i], OUTPUT);
        analogWrite(VALVE_PINS[i], 0);
    }
    vs_init(&state, millis());
    write_outputs();
    Serial.begin(115200);
}

void loop(void)
{
    while (Serial.available() > 0) {
        const int byte = Serial.read();
        if (byte < 0) {
            break;
        }
        if (vs_feed(&state, (uint8_t)byte, millis(), reply)) {
            write_outputs(); /* apply before acknowledging: the ACK reports what is applied */
            Serial.write(reply, VS_ACK_LEN);
        }
    }
    if (vs_poll(&state, millis())) {
        write_outputs();
    }
}
