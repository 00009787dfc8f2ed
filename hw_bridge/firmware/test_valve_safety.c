/*
 * Host-side unit test of valve_safety.c. Built and run by tests/hw_bridge/test_hw_firmware.py:
 *   cc -std=c99 -Wall -Wextra -Werror valve_safety.c test_valve_safety.c -o test_valve_safety
 * Exits 0 when every check passes; prints the failing check and exits 1 otherwise.
 *
 * With the argument "replay" it instead reads lines "<t_ms> <hex bytes>" (or "<t_ms> -" to only
 * poll the watchdog) from stdin and prints, per line, the replies produced (hex, space separated,
 * or "-") and the applied pressures, so that the Python simulated board can be checked against it.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "valve_safety.h"

static int failures = 0;

#define CHECK(cond)                                                        \
    do {                                                                   \
        if (!(cond)) {                                                     \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);         \
            failures++;                                                    \
        }                                                                  \
    } while (0)

static size_t make_cmd(uint8_t kind, uint8_t seq, const uint16_t v[4], uint8_t out[VS_CMD_LEN])
{
    int i;
    uint16_t crc;
    out[0] = 0xA5;
    out[1] = 0x5A;
    out[2] = kind;
    out[3] = seq;
    for (i = 0; i < 4; i++) {
        out[4 + 2 * i] = (uint8_t)(v[i] & 0xFF);
        out[5 + 2 * i] = (uint8_t)(v[i] >> 8);
    }
    crc = vs_crc16_arc(&out[2], 10);
    out[12] = (uint8_t)(crc & 0xFF);
    out[13] = (uint8_t)(crc >> 8);
    return VS_CMD_LEN;
}

/* Feed a whole buffer; return the number of replies; the last one is left in reply. */
static int feed_all(vs_state_t *s, const uint8_t *buf, size_t n, uint32_t t, uint8_t reply[VS_ACK_LEN])
{
    size_t i;
    int replies = 0;
    for (i = 0; i < n; i++) {
        replies += vs_feed(s, buf[i], t, reply);
    }
    return replies;
}

static uint16_t reply_u16(const uint8_t *reply, int offset)
{
    return (uint16_t)(reply[offset] | (reply[offset + 1] << 8));
}

static void test_crc_vectors(void)
{
    const char *texts[] = {"INIT:", "VER:0", "TSTART:", "BX:0801", "TX:0801", "PHSR:00", "OKAY",
                           "RESET", "COMM:50000"};
    const uint16_t want[] = {0xE3A5, 0x65EE, 0x5423, 0x00EC, 0xC19B, 0x20FF, 0xA896, 0xBE6F, 0x0048};
    size_t i;
    for (i = 0; i < sizeof(want) / sizeof(want[0]); i++) {
        CHECK(vs_crc16_arc((const uint8_t *)texts[i], strlen(texts[i])) == want[i]);
    }
}

static void test_vent_at_boot(void)
{
    vs_state_t s;
    uint8_t reply[VS_ACK_LEN];
    uint8_t cmd[VS_CMD_LEN];
    const uint16_t v[4] = {100, 0, 0, 0};
    memset(&s, 0xFF, sizeof(s)); /* garbage RAM at power-on */
    vs_init(&s, 1234);
    CHECK(vs_is_vented(&s));
    CHECK(s.period_ms == VS_DEFAULT_PERIOD_MS);
    make_cmd(VS_CMD_SET, 1, v, cmd);
    CHECK(feed_all(&s, cmd, sizeof(cmd), 1300, reply) == 1);
    CHECK(reply[2] == VS_ACK);
    CHECK(reply[4] & VS_FLAG_BOOT);
    CHECK(reply_u16(reply, 5) == 100);
    make_cmd(VS_CMD_SET, 2, v, cmd);
    CHECK(feed_all(&s, cmd, sizeof(cmd), 1400, reply) == 1);
    CHECK((reply[4] & VS_FLAG_BOOT) == 0); /* reported once */
}

static void test_clamp(void)
{
    vs_state_t s;
    uint8_t reply[VS_ACK_LEN];
    uint8_t cmd[VS_CMD_LEN];
    const uint16_t v[4] = {65535, 500, 501, 0};
    vs_init(&s, 0);
    make_cmd(VS_CMD_SET, 7, v, cmd);
    CHECK(feed_all(&s, cmd, sizeof(cmd), 10, reply) == 1);
    CHECK(reply[2] == VS_ACK && reply[3] == 7);
    CHECK(reply[4] & VS_FLAG_CLAMPED);
    CHECK(s.applied_mbar[0] == 500 && s.applied_mbar[1] == 500 && s.applied_mbar[2] == 500);
    CHECK(s.applied_mbar[3] == 0);
    CHECK(reply_u16(reply, 5) == 500 && reply_u16(reply, 9) == 500);
    CHECK(vs_clamp_mbar(0) == 0 && vs_clamp_mbar(499) == 499 && vs_clamp_mbar(0xFFFFFFFFu) == 500);
    CHECK(reply_u16(reply, 13) == vs_crc16_arc(&reply[2], 11));
}

static void test_watchdog(void)
{
    vs_state_t s;
    uint8_t reply[VS_ACK_LEN];
    uint8_t cmd[VS_CMD_LEN];
    const uint16_t v[4] = {200, 300, 0, 0};
    const uint16_t cfg[4] = {100, 0, 0, 0};
    vs_init(&s, 0);
    make_cmd(VS_CMD_CONFIG, 1, cfg, cmd);
    CHECK(feed_all(&s, cmd, sizeof(cmd), 0, reply) == 1);
    CHECK(s.period_ms == 100 && vs_watchdog_ms(&s) == 300);
    make_cmd(VS_CMD_SET, 2, v, cmd);
    feed_all(&s, cmd, sizeof(cmd), 1000, reply);
    CHECK(!vs_is_vented(&s));
    CHECK(vs_poll(&s, 1299) == 0 && !vs_is_vented(&s)); /* 2.99 periods: still on */
    CHECK(vs_poll(&s, 1300) == 0 && !vs_is_vented(&s));
    CHECK(vs_poll(&s, 1301) == 1 && vs_is_vented(&s));  /* past 3 periods: vented */
    CHECK(s.watchdog_vents == 1);
    CHECK(vs_poll(&s, 5000) == 0 && s.watchdog_vents == 1); /* vents once */
    make_cmd(VS_CMD_SET, 3, v, cmd);
    feed_all(&s, cmd, sizeof(cmd), 5001, reply);
    CHECK(reply[4] & VS_FLAG_WATCHDOG); /* the host is told */
    CHECK(s.applied_mbar[0] == 200);
    /* millis() wrap-around: 0xFFFFFF00 -> 0x00000010 is 272 ms, not a huge gap */
    vs_init(&s, 0xFFFFFF00u);
    feed_all(&s, cmd, sizeof(cmd), 0xFFFFFF00u, reply);
    CHECK(vs_poll(&s, 0x00000010u) == 0 && !vs_is_vented(&s));
    CHECK(vs_poll(&s, 0x00000300u) == 1 && vs_is_vented(&s)); /* 1024 ms > 900 ms */
}

static void test_config_clamp(void)
{
    vs_state_t s;
    uint8_t reply[VS_ACK_LEN];
    uint8_t cmd[VS_CMD_LEN];
    const uint16_t tiny[4] = {1, 0, 0, 0};
    const uint16_t huge[4] = {60000, 0, 0, 0};
    vs_init(&s, 0);
    make_cmd(VS_CMD_CONFIG, 1, tiny, cmd);
    feed_all(&s, cmd, sizeof(cmd), 0, reply);
    CHECK(s.period_ms == VS_MIN_PERIOD_MS && (reply[4] & VS_FLAG_CLAMPED));
    make_cmd(VS_CMD_CONFIG, 2, huge, cmd);
    feed_all(&s, cmd, sizeof(cmd), 0, reply);
    CHECK(s.period_ms == VS_MAX_PERIOD_MS && vs_watchdog_ms(&s) == 3000);
}

static void test_bad_frames(void)
{
    vs_state_t s;
    uint8_t reply[VS_ACK_LEN];
    uint8_t cmd[VS_CMD_LEN];
    uint8_t stream[3 + 2 * VS_CMD_LEN];
    const uint16_t v[4] = {150, 0, 0, 250};
    const uint16_t zero[4] = {0, 0, 0, 0};
    vs_init(&s, 0);
    make_cmd(VS_CMD_SET, 9, v, cmd);
    cmd[6] ^= 0x01; /* corrupt a payload byte */
    CHECK(feed_all(&s, cmd, sizeof(cmd), 10, reply) == 1);
    CHECK(reply[2] == VS_NAK && reply[4] == VS_NAK_BAD_CRC);
    CHECK(vs_is_vented(&s) && s.crc_errors == 1);
    /* a bad CRC does not feed the watchdog */
    make_cmd(VS_CMD_SET, 10, v, cmd);
    feed_all(&s, cmd, sizeof(cmd), 20, reply);
    cmd[12] ^= 0xFF;
    feed_all(&s, cmd, sizeof(cmd), 300, reply);
    CHECK(vs_poll(&s, 921) == 1);
    /* garbage, then a valid frame: the parser resynchronises */
    vs_init(&s, 0);
    stream[0] = 0x00;
    stream[1] = 0xA5;
    stream[2] = 0x13;
    make_cmd(VS_CMD_SET, 11, v, &stream[3]);
    make_cmd(VS_CMD_VENT, 12, zero, &stream[3 + VS_CMD_LEN]);
    CHECK(feed_all(&s, stream, 3 + VS_CMD_LEN, 5, reply) == 1);
    CHECK(reply[2] == VS_ACK && reply[3] == 11 && s.applied_mbar[3] == 250);
    CHECK(feed_all(&s, &stream[3 + VS_CMD_LEN], VS_CMD_LEN, 6, reply) == 1);
    CHECK(reply[2] == VS_ACK && reply[3] == 12 && vs_is_vented(&s) && (reply[4] & VS_FLAG_VENTED));
    /* unknown type with a valid CRC -> NAK, nothing applied */
    make_cmd(0x7E, 13, v, cmd);
    CHECK(feed_all(&s, cmd, sizeof(cmd), 7, reply) == 1);
    CHECK(reply[2] == VS_NAK && reply[4] == VS_NAK_BAD_TYPE && vs_is_vented(&s));
}

static int hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

static int replay(void)
{
    vs_state_t s;
    char line[4096];
    uint8_t reply[VS_ACK_LEN];
    int first = 1;
    while (fgets(line, sizeof(line), stdin) != NULL) {
        char *end;
        char *p;
        int i, produced = 0;
        const unsigned long t = strtoul(line, &end, 10);
        if (end == line) continue;
        if (first) {
            vs_init(&s, (uint32_t)t);
            first = 0;
        }
        vs_poll(&s, (uint32_t)t);
        for (p = end; *p != '\0'; p++) {
            int hi = hexval(p[0]), lo;
            if (hi < 0) continue;
            lo = hexval(p[1]);
            if (lo < 0) break;
            if (vs_feed(&s, (uint8_t)(hi * 16 + lo), (uint32_t)t, reply)) {
                for (i = 0; i < VS_ACK_LEN; i++) printf("%02x", reply[i]);
                printf(" ");
                produced = 1;
            }
            p++;
        }
        if (!produced) printf("- ");
        printf("| %u %u %u %u\n", s.applied_mbar[0], s.applied_mbar[1], s.applied_mbar[2],
               s.applied_mbar[3]);
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "replay") == 0) {
        return replay();
    }
    test_crc_vectors();
    test_vent_at_boot();
    test_clamp();
    test_watchdog();
    test_config_clamp();
    test_bad_frames();
    if (failures == 0) {
        printf("OK all checks passed\n");
        return 0;
    }
    printf("%d checks failed\n", failures);
    return 1;
}
