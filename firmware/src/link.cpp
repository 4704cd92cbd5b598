#include "link.h"

#include "gcs.h"
#include "hal.h"
#include "signing.h"

mavlink_system_t mavlink_system = {VEHICLE_SYSTEM, VEHICLE_COMPONENT};

// The generated send functions end here: the frame goes into the TX ring (callers
// checked its room first, so nothing waits).
void mav_send_bytes(mavlink_channel_t chan, const uint8_t *buf, uint16_t len) { hal::uart_write(buf, len); }

LinkCounters link_counters;

namespace {

enum { SILENCE_MS = 20 };  // mid-frame silence after which a frame is taken as cut short

// The bytes of the frame being parsed: when it fails its CRC (a false start byte inside
// noise, or a frame cut short), parsing starts again at the byte after its start, so a real
// frame swallowed by a false header is still found (as pymavlink resynchronises).
struct Parser {
    mavlink_message_t msg;
    mavlink_status_t status;
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t frame_len;
    uint8_t replay[MAVLINK_MAX_PACKET_LEN + 64];  // + the rest of one UART read (see task_rx)
    uint16_t replay_len, replay_pos;
    bool verified_one;  // a signature was checked (8 ms of SHA-256): end this pass
    uint32_t last_rx_ms;
};
Parser p;

// Replay what followed the false start, ahead of what was still to be replayed.
void resync() {
    uint16_t rest = (uint16_t)(p.replay_len - p.replay_pos);
    uint16_t n = p.frame_len > 1 ? (uint16_t)(p.frame_len - 1) : 0;
    if (n + rest > sizeof(p.replay)) n = (uint16_t)(sizeof(p.replay) - rest);
    memmove(p.replay + n, p.replay + p.replay_pos, rest);
    memcpy(p.replay, p.frame + 1, n);
    p.replay_len = (uint16_t)(n + rest);
    p.replay_pos = 0;
    p.frame_len = 0;
    // A bad frame flagged as signed leaves the parser waiting for its signature: start over.
    p.status.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

void feed(uint8_t c, uint32_t now) {
    if (p.status.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        if (c != MAVLINK_STX && c != MAVLINK_STX_MAVLINK1) return;
        p.frame_len = 0;
    }
    if (p.frame_len < sizeof(p.frame)) p.frame[p.frame_len++] = c;
    uint8_t r = mavlink_frame_char_buffer(&p.msg, &p.status, c, 0, 0);
    if (r == MAVLINK_FRAMING_INCOMPLETE && p.status.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        // The parser gave up on a header (an incompatibility flag it does not know): a real
        // frame may start among the bytes it took.
        link_counters.crc_errors++;
        resync();
        return;
    }
    if ((r == MAVLINK_FRAMING_OK || r == MAVLINK_FRAMING_BAD_SIGNATURE) && p.status.signing &&
        (p.msg.incompat_flags & MAVLINK_IFLAG_SIGNED))
        p.verified_one = true;
    if (r == MAVLINK_FRAMING_OK) {
        p.frame_len = 0;
        link_counters.rx_frames++;
        gcs_handle(p.msg, now);
    } else if (r == MAVLINK_FRAMING_BAD_SIGNATURE) {
        p.frame_len = 0;
        signing_note_reject(p.msg);
    } else if (r == MAVLINK_FRAMING_BAD_CRC) {
        if (mavlink_get_msg_entry(p.msg.msgid)) link_counters.crc_errors++;
        else link_counters.unknown_ids++;
        resync();
    }
}

}  // namespace

mavlink_status_t &link_rx_status() { return p.status; }

bool for_us(uint8_t sys, uint8_t comp) {
    return (sys == 0 || sys == VEHICLE_SYSTEM) && (comp == 0 || comp == VEHICLE_COMPONENT);
}

bool task_rx(uint32_t now_us) {
    uint32_t now = hal::millis();
    bool worked = false;
    p.verified_one = false;
    // Everything the RX ring holds, in 64-byte reads (a loop pass can take a few ms: one read
    // a pass would fall behind a full line and let the ring overflow).
    for (uint8_t pass = 0; pass < 8 && !p.verified_one; pass++) {
        uint8_t buf[64];
        // Bytes deferred after a signature check are parsed first; new ones only while they fit.
        uint16_t n =
            sizeof(p.replay) - (p.replay_len - p.replay_pos) >= sizeof(buf) ? hal::uart_read(buf, sizeof(buf)) : 0;
        if (n) p.last_rx_ms = now;
        if (!n && p.replay_pos == p.replay_len) {
            if (pass > 0) break;
            // A frame cut short (or a false header in noise) would wait for bytes that never
            // come and swallow the next real frame: after 20 ms of silence, start over.
            if (p.status.parse_state <= MAVLINK_PARSE_STATE_IDLE || now - p.last_rx_ms < SILENCE_MS) return false;
            link_counters.truncated++;
            resync();
        }
        worked = true;
        uint16_t i = 0;
        while ((p.replay_pos < p.replay_len || i < n) && !p.verified_one) {
            if (p.replay_pos < p.replay_len) feed(p.replay[p.replay_pos++], now);
            else feed(buf[i++], now);
        }
        // After a signature check, the rest waits for the next pass of the loop: one SHA-256
        // per pass keeps the 5 ms control tick from waiting for several (the ring holds 44 ms).
        uint16_t rest = (uint16_t)(p.replay_len - p.replay_pos);
        memmove(p.replay, p.replay + p.replay_pos, rest);
        uint16_t more = (uint16_t)(n - i);
        if (rest + more > sizeof(p.replay)) more = (uint16_t)(sizeof(p.replay) - rest);  // cannot happen: 280 + 64
        memcpy(p.replay + rest, buf + i, more);
        p.replay_len = (uint16_t)(rest + more);
        p.replay_pos = 0;
        if (!n) break;
    }
    return worked;
}
