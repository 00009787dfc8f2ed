/*
 * Valve-board safety logic, in plain C so that it runs on the Arduino MEGA and is unit-tested
 * on the host with the system C compiler (tests/hw_bridge/test_hw_firmware.py).
 *
 * Protocol (see hw_bridge/valve.py for the host side):
 *   host -> board, 14 bytes: A5 5A | type | seq | 4 x u16 LE | CRC-16/ARC(bytes 2..11) u16 LE
 *     type 0x01 SET (mbar set-points), 0x02 VENT, 0x03 CONFIG (v0 = control period, ms)
 *   board -> host, 15 bytes: 5A A5 | type | seq | flags | 4 x u16 LE applied mbar | CRC(2..12)
 *     type 0x81 ACK, 0x82 NAK (flags = reason: 1 bad CRC, 2 unknown type)
 *
 * Safety rules:
 *   - vent (all chambers 0 mbar) at boot;
 *   - every set-point clamped to [0, VS_MAX_MBAR] = 500 mbar (0.5 bar), whatever the host sends;
 *   - watchdog: no valid frame for VS_WATCHDOG_PERIODS control periods -> vent.
 * Times are milliseconds from a free-running counter (Arduino millis()); wrap-around is handled.
 */
#ifndef VALVE_SAFETY_H
#define VALVE_SAFETY_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define VS_CHAMBERS 4
#define VS_MAX_MBAR 500u
#define VS_CMD_LEN 14
#define VS_ACK_LEN 15
#define VS_DEFAULT_PERIOD_MS 300u
#define VS_MIN_PERIOD_MS 20u
#define VS_MAX_PERIOD_MS 1000u
#define VS_WATCHDOG_PERIODS 3u

#define VS_CMD_SET 0x01
#define VS_CMD_VENT 0x02
#define VS_CMD_CONFIG 0x03
#define VS_ACK 0x81
#define VS_NAK 0x82

#define VS_FLAG_CLAMPED 0x01
#define VS_FLAG_VENTED 0x02
#define VS_FLAG_WATCHDOG 0x04
#define VS_FLAG_BOOT 0x08

#define VS_NAK_BAD_CRC 1
#define VS_NAK_BAD_TYPE 2

typedef struct {
    uint16_t applied_mbar[VS_CHAMBERS]; /* what the valves are driven to, mbar */
    uint16_t period_ms;                 /* control period; watchdog = 3 periods */
    uint32_t last_valid_ms;             /* time of the last valid frame */
    uint8_t rx[VS_CMD_LEN];             /* partial frame being received */
    uint8_t rx_len;
    uint8_t pending_flags;              /* WATCHDOG / BOOT, reported once in the next ACK */
    uint32_t crc_errors;
    uint32_t watchdog_vents;
} vs_state_t;

/* CRC-16/ARC: poly 0x8005 reflected (0xA001), init 0, no final XOR. */
uint16_t vs_crc16_arc(const uint8_t *data, size_t len);

/* Clamp a requested set-point to [0, VS_MAX_MBAR]. */
uint16_t vs_clamp_mbar(uint32_t requested_mbar);

/* Power-on: vent every chamber, default period, watchdog armed from now_ms. */
void vs_init(vs_state_t *s, uint32_t now_ms);

/* Vent every chamber now. */
void vs_vent(vs_state_t *s);

/* Watchdog time-out in ms for the current period. */
uint32_t vs_watchdog_ms(const vs_state_t *s);

/*
 * Feed one received byte. Returns 1 and fills reply[VS_ACK_LEN] when a frame completed (ACK or
 * NAK to send back), else 0.
 */
int vs_feed(vs_state_t *s, uint8_t byte, uint32_t now_ms, uint8_t reply[VS_ACK_LEN]);

/* Call every loop iteration: vents and returns 1 when the watchdog expires, else 0. */
int vs_poll(vs_state_t *s, uint32_t now_ms);

/* 1 when every chamber is at 0 mbar. */
int vs_is_vented(const vs_state_t *s);

#ifdef __cplusplus
}
#endif

#endif /* VALVE_SAFETY_H */
