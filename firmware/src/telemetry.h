// The board's messages: how each is encoded from the board's state, and the telemetry
// plan that sends them periodically (by default ATTITUDE, SCALED_IMU and SERVO_OUTPUT_RAW at
// 50 Hz, SCALED_PRESSURE2 and ALTITUDE at 10 Hz, VFR_HUD at 5 Hz, HEARTBEAT and SYS_STATUS at
// 1 Hz). A periodic message that finds no room in the TX ring is skipped and counted
// (drop_rate_comm).
#pragma once
#include <stdint.h>

void send_heartbeat();
void send_sys_status();
void send_home();
void send_autopilot_version();
void send_servo_values(uint32_t t_us, uint16_t port, uint16_t stbd, uint16_t vert);
// The pins' servo values in 2 bits each, so a report waiting in the queue still shows the
// pins of its own tick.
uint8_t pack_servo();
uint16_t unpack_servo(uint8_t packed, uint8_t i);

// The messages of the plan, sent once more on request (MAV_CMD_REQUEST_MESSAGE).
bool is_plan_message(uint32_t msgid);
void send_plan_message(uint16_t msgid, uint32_t now_ms);

// MAV_CMD_SET_MESSAGE_INTERVAL: -1 stops a message of the plan, 0 gives it its default
// period, a positive interval [us] from 20 000 (50 Hz) to 65 535 000 sets it; a MAV_RESULT,
// a refusal said in words. HEARTBEAT stays at 1 Hz.
uint8_t set_message_interval(float msgid, float interval_us);
// MESSAGE_INTERVAL's interval: > 0 sent that often, -1 stopped, 0 not a message it sends.
int32_t message_interval_us(uint32_t msgid);

struct TelemetryCounters {
    uint32_t tx_skipped;      // periodic messages skipped since boot
    uint16_t drop_rate_comm;  // share skipped in the last second [1/100 %]
};
extern TelemetryCounters telemetry;

void telemetry_start(uint32_t now_ms);
bool task_telemetry(uint32_t now_us);
