#include "signing.h"

#include <string.h>

#include "link.h"
#include "outbox.h"
#include "pgm.h"
#include "records.h"
#include "text.h"

namespace {

enum { N_REJECT_KINDS = 4, REJECT_NOTE_MS = 1000 };
enum { REJ_UNSIGNED, REJ_BAD, REJ_REPLAY };

struct Reject { uint8_t kind; uint16_t n; uint32_t msgid; };

struct Signing {
    mavlink_signing_t lib;
    mavlink_signing_streams_t streams;
    bool on;
    Reject rejects[N_REJECT_KINDS];  // refused since the last note, by kind and message
    uint8_t n_rejects;
    uint32_t next_note_ms;
};
Signing sg;

// As firmware_sim: HEARTBEAT and requests for data may come unsigned.
bool accept_unsigned(const mavlink_status_t *status, uint32_t msgid) {
    return msgid == MAVLINK_MSG_ID_HEARTBEAT || msgid == MAVLINK_MSG_ID_PARAM_REQUEST_LIST ||
           msgid == MAVLINK_MSG_ID_PARAM_REQUEST_READ || msgid == MAVLINK_MSG_ID_REQUEST_DATA_STREAM;
}

void enable(bool on, const uint8_t *key) {
    sg.on = on;
    mavlink_status_t &rx = link_rx_status();
    if (on) {
        memcpy(sg.lib.secret_key, key, sizeof(sg.lib.secret_key));
        sg.lib.link_id = 0;
        sg.lib.flags = 0;  // verify only: the AVR cannot afford to sign its telemetry (INTERFACE.md)
        if (signing_record_timestamp() > sg.lib.timestamp) sg.lib.timestamp = signing_record_timestamp();
        sg.lib.accept_unsigned_callback = accept_unsigned;
        rx.signing = &sg.lib;
        rx.signing_streams = &sg.streams;
    } else {
        rx.signing = 0;
        rx.signing_streams = 0;
    }
}

struct MsgName { uint16_t id; char name[32]; };
const MsgName MSG_NAMES[] PROGMEM = {
    {MAVLINK_MSG_ID_HEARTBEAT, "HEARTBEAT"}, {MAVLINK_MSG_ID_SET_MODE, "SET_MODE"},
    {MAVLINK_MSG_ID_PARAM_REQUEST_READ, "PARAM_REQUEST_READ"}, {MAVLINK_MSG_ID_PARAM_REQUEST_LIST, "PARAM_REQUEST_LIST"},
    {MAVLINK_MSG_ID_PARAM_SET, "PARAM_SET"}, {MAVLINK_MSG_ID_MANUAL_CONTROL, "MANUAL_CONTROL"},
    {MAVLINK_MSG_ID_COMMAND_LONG, "COMMAND_LONG"}, {MAVLINK_MSG_ID_COMMAND_INT, "COMMAND_INT"},
    {MAVLINK_MSG_ID_HIL_SENSOR, "HIL_SENSOR"}, {MAVLINK_MSG_ID_SETUP_SIGNING, "SETUP_SIGNING"},
    {MAVLINK_MSG_ID_MISSION_COUNT, "MISSION_COUNT"}, {MAVLINK_MSG_ID_MISSION_ITEM_INT, "MISSION_ITEM_INT"},
    {MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, "SET_POSITION_TARGET_LOCAL_NED"},
};

void msg_name(uint32_t id, char *out, uint8_t n) {
    for (uint8_t i = 0; i < sizeof(MSG_NAMES) / sizeof(MSG_NAMES[0]); i++) {
        if (pgm_u16(&MSG_NAMES[i].id) == id) {
            uint8_t k = 0;
            for (; k + 1 < n && k < sizeof(MSG_NAMES[i].name) && pgm_u8(&MSG_NAMES[i].name[k]); k++)
                out[k] = (char)pgm_u8(&MSG_NAMES[i].name[k]);
            out[k] = 0;
            return;
        }
    }
    text_format(out, n, FSTR("msg %lu"), (unsigned long)id);
}

}  // namespace

void signing_announce(uint32_t now) {
    if (!sg.n_rejects || (int32_t)(now - sg.next_note_ms) < 0) return;
    for (uint8_t i = 0; i < sg.n_rejects; i++) {
        const Reject &r = sg.rejects[i];
        char name[24];
        msg_name(r.msgid, name, sizeof(name));
        if (r.kind == REJ_UNSIGNED) say(MAV_SEVERITY_WARNING, FSTR("Signing refused %u: unsigned %s"), (unsigned)r.n, name);
        else if (r.kind == REJ_BAD) say(MAV_SEVERITY_WARNING, FSTR("Signing refused %u: bad signature %s"), (unsigned)r.n, name);
        else say(MAV_SEVERITY_WARNING, FSTR("Signing refused %u: replayed %s"), (unsigned)r.n, name);
    }
    sg.n_rejects = 0;
    sg.next_note_ms = now + REJECT_NOTE_MS;
}

void signing_load() {
    uint8_t key[SIGNING_KEY_LEN];
    uint64_t ts;
    bool ok = signing_record_load(key, &ts);
    sg.lib.timestamp = 0;
    enable(ok, key);
}

bool signing_on() { return sg.on; }

void signing_setup_msg(const mavlink_setup_signing_t &s) {
    if (!for_us(s.target_system, s.target_component)) return;
    bool zero = true;
    for (uint8_t i = 0; i < SIGNING_KEY_LEN; i++) zero &= s.secret_key[i] == 0;
    // With a key set, this frame reached us only because it verified with that key.
    if (zero) {
        signing_record_clear();
        enable(false, 0);
        say(MAV_SEVERITY_NOTICE, FSTR("Signing key cleared"));
        return;
    }
    uint64_t ts = s.initial_timestamp > sg.lib.timestamp ? s.initial_timestamp : sg.lib.timestamp;
    sg.lib.timestamp = ts;
    memset(&sg.streams, 0, sizeof(sg.streams));
    signing_record_store(s.secret_key, ts);
    enable(true, s.secret_key);
    say(MAV_SEVERITY_NOTICE, FSTR("Signing key set"));
}

void signing_note_reject(const mavlink_message_t &m) {
    link_counters.sign_rejects++;
    uint8_t kind = REJ_UNSIGNED;
    if (m.incompat_flags & MAVLINK_IFLAG_SIGNED)
        kind = sg.lib.last_status == MAVLINK_SIGNING_STATUS_BAD_SIGNATURE ? REJ_BAD : REJ_REPLAY;
    for (uint8_t i = 0; i < sg.n_rejects; i++) {
        if (sg.rejects[i].kind == kind && sg.rejects[i].msgid == m.msgid) {
            sg.rejects[i].n++;
            return;
        }
    }
    if (sg.n_rejects < N_REJECT_KINDS) {
        sg.rejects[sg.n_rejects].kind = kind;
        sg.rejects[sg.n_rejects].msgid = m.msgid;
        sg.rejects[sg.n_rejects].n = 1;
        sg.n_rejects++;
    }
}

void signing_tick() {
    if (sg.on) sg.lib.timestamp += 10000;  // 100 ms in 10 us units
}

void signing_save_timestamp() {
    if (sg.on && sg.lib.timestamp > signing_record_timestamp()) signing_record_store_timestamp(sg.lib.timestamp);
}
