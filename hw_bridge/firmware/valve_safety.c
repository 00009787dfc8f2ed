/* Valve-board safety logic; see valve_safety.h for the protocol and the rules. */
#include "valve_safety.h"

#include <string.h>

uint16_t vs_crc16_arc(const uint8_t *data, size_t len)
{
    uint16_t crc = 0;
    size_t i;
    int bit;
    for (i = 0; i < len; i++) {
        crc ^= data[i];
        for (bit = 0; bit < 8; bit++) {
            crc = (crc & 1u) ? (uint16_t)((crc >> 1) ^ 0xA001u) : (uint16_t)(crc >> 1);
        }
    }
    return crc;
}

uint16_t vs_clamp_mbar(uint32_t requested_mbar)
{
    return (uint16_t)(requested_mbar > VS_MAX_MBAR ? VS_MAX_MBAR : requested_mbar);
}

void vs_vent(vs_state_t *s)
{
    int i;
    for (i = 0; i < VS_CHAMBERS; i++) {
        s->applied_mbar[i] = 0;
    }
}

void vs_init(vs_state_t *s, uint32_t now_ms)
{
    memset(s, 0, sizeof(*s));
    vs_vent(s);
    s->period_ms = VS_DEFAULT_PERIOD_MS;
    s->last_valid_ms = now_ms;
    s->pending_flags = VS_FLAG_BOOT;
}

uint32_t vs_watchdog_ms(const vs_state_t *s)
{
    return (uint32_t)s->period_ms * VS_WATCHDOG_PERIODS;
}

int vs_is_vented(const vs_state_t *s)
{
    int i;
    for (i = 0; i < VS_CHAMBERS; i++) {
        if (s->applied_mbar[i] != 0) {
            return 0;
        }
    }
    return 1;
}

static uint16_t get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void make_reply(const vs_state_t *s, uint8_t kind, uint8_t seq, uint8_t flags,
                       uint8_t reply[VS_ACK_LEN])
{
    int i;
    reply[0] = 0x5A;
    reply[1] = 0xA5;
    reply[2] = kind;
    reply[3] = seq;
    reply[4] = flags;
    for (i = 0; i < VS_CHAMBERS; i++) {
        put_u16(&reply[5 + 2 * i], s->applied_mbar[i]);
    }
    put_u16(&reply[13], vs_crc16_arc(&reply[2], 11));
}

/* Drop the first byte of the receive buffer and realign on the next 0xA5, if any. */
static void resync(vs_state_t *s)
{
    uint8_t i;
    for (i = 1; i < s->rx_len; i++) {
        if (s->rx[i] == 0xA5 && (i + 1 == s->rx_len || s->rx[i + 1] == 0x5A)) {
            break;
        }
    }
    memmove(s->rx, s->rx + i, (size_t)(s->rx_len - i));
    s->rx_len = (uint8_t)(s->rx_len - i);
}

static int handle_frame(vs_state_t *s, uint32_t now_ms, uint8_t reply[VS_ACK_LEN])
{
    const uint8_t kind = s->rx[2];
    const uint8_t seq = s->rx[3];
    uint8_t flags = 0;
    int i;
    if (get_u16(&s->rx[12]) != vs_crc16_arc(&s->rx[2], 10)) {
        s->crc_errors++;
        make_reply(s, VS_NAK, seq, VS_NAK_BAD_CRC, reply);
        resync(s);
        return 1;
    }
    s->rx_len = 0;
    if (kind == VS_CMD_SET) {
        for (i = 0; i < VS_CHAMBERS; i++) {
            const uint16_t requested = get_u16(&s->rx[4 + 2 * i]);
            s->applied_mbar[i] = vs_clamp_mbar(requested);
            if (s->applied_mbar[i] != requested) {
                flags |= VS_FLAG_CLAMPED;
            }
        }
    } else if (kind == VS_CMD_VENT) {
        vs_vent(s);
    } else if (kind == VS_CMD_CONFIG) {
        uint16_t period = get_u16(&s->rx[4]);
        if (period < VS_MIN_PERIOD_MS) {
            period = VS_MIN_PERIOD_MS;
            flags |= VS_FLAG_CLAMPED;
        } else if (period > VS_MAX_PERIOD_MS) {
            period = VS_MAX_PERIOD_MS;
            flags |= VS_FLAG_CLAMPED;
        }
        s->period_ms = period;
    } else {
        make_reply(s, VS_NAK, seq, VS_NAK_BAD_TYPE, reply);
        return 1;
    }
    s->last_valid_ms = now_ms;
    flags |= s->pending_flags;
    s->pending_flags = 0;
    if (vs_is_vented(s)) {
        flags |= VS_FLAG_VENTED;
    }
    make_reply(s, VS_ACK, seq, flags, reply);
    return 1;
}

int vs_feed(vs_state_t *s, uint8_t byte, uint32_t now_ms, uint8_t reply[VS_ACK_LEN])
{
    if (s->rx_len == 0 && byte != 0xA5) {
        return 0;
    }
    if (s->rx_len == 1 && byte != 0x5A) {
        s->rx_len = (byte == 0xA5) ? 1 : 0;
        return 0;
    }
    s->rx[s->rx_len++] = byte;
    if (s->rx_len < VS_CMD_LEN) {
        return 0;
    }
    return handle_frame(s, now_ms, reply);
}

int vs_poll(vs_state_t *s, uint32_t now_ms)
{
    if ((uint32_t)(now_ms - s->last_valid_ms) <= vs_watchdog_ms(s)) {
        return 0;
    }
    /* Re-arm so that a silent host does not vent (and count) on every loop iteration. */
    s->last_valid_ms = now_ms;
    if (vs_is_vented(s)) {
        return 0;
    }
    vs_vent(s);
    s->watchdog_vents++;
    s->pending_flags |= VS_FLAG_WATCHDOG;
    return 1;
}
