// The firmware's application: the task table, boot, and the loop (the contract of
// firmware/INTERFACE.md). Built for the AVR (main_avr.cpp) and for the host tests, which
// drive app_loop_once() on a simulated clock.
#pragma once
#include <stdint.h>

#include "scheduler.h"

void app_setup();
void app_loop_once();

const Scheduler &app_scheduler();
uint8_t app_reset_cause();  // MCUSR as read at reset

// Read-only views for the host tests.
struct AppView {
    bool armed;
    uint8_t mode;
    bool failsafe;
    bool hil;
    bool imu_present, mag_present, baro_present;
    uint8_t porta;
    int8_t levels[3];
    float roll, pitch, yaw;
    float depth_m;
    float battery_V;
    uint32_t rx_frames, crc_errors, unknown_ids, sign_rejects, tx_skipped, replies_dropped;
    uint32_t loop_max_us;
    float idle_pct;
    uint32_t relay_ops[6];
    uint32_t counter_saves;
};
void app_view(AppView *v);
