// What the board sends besides its periodic telemetry: replies to requests, STATUSTEXTs and
// relay-change reports, queued in the order they arose and sent by the output task as the
// TX ring has room, so a handler never waits for the line. Both queues are fixed-size; when
// one is full the new entry is dropped and counted (replies_dropped).
#pragma once
#include <stdint.h>

enum ReplyKind : uint8_t {
    R_TEXT, R_ACK, R_PARAM, R_HEARTBEAT, R_SYS_STATUS, R_SERVO, R_AUTOPILOT_VERSION, R_MSG, R_HOME,
    R_MISSION_COUNT, R_MISSION_ACK, R_MISSION_REQUEST, R_MISSION_ITEM, R_MSG_INTERVAL, R_FTP_NAK,
};

// What each kind carries in a, b and t (a station is system << 8 | component: who asked):
//   R_ACK              a command, b result, t the station
//   R_PARAM            a index
//   R_SERVO            b the pins (pack_servo), t micros() at the pin write
//   R_MSG              a message id (one of the telemetry plan)
//   R_MISSION_COUNT    a the station, b mission type, t count
//   R_MISSION_ACK      a the station, b mission type, t result
//   R_MISSION_REQUEST  a the station, b mission type, t seq
//   R_MISSION_ITEM     a the station, t seq (of the kept mission)
//   R_MSG_INTERVAL     a message id, t interval [us] (int32)
//   R_FTP_NAK          a the station, b the request's opcode, t its seq + 1 | session << 16
struct Reply { uint8_t kind, b; uint16_t a; uint32_t t; };

bool push_reply(uint8_t kind, uint16_t a = 0, uint8_t b = 0, uint32_t t = 0);
bool reply_pending(uint8_t kind);

// A STATUSTEXT (format in flash; at most 50 characters, as the message carries).
void say(uint8_t severity, const char *fmt_P, ...);
void say_raw(uint8_t severity, const char *text);

// Whether a frame of payload_len fits the TX ring now; telemetry keeps half the ring for replies.
bool room(uint16_t payload_len, bool telemetry);

bool task_output(uint32_t now_us);
uint32_t replies_dropped();
