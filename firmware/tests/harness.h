// The host tests' harness: a small test runner, and a ground station built from the same
// generated library (its own copy of the library's helpers and channel status, so its own
// sequence and signing, as a separate station has) that speaks to the whole firmware on
// the host HAL. Each application test (APP_TEST) runs in a forked child, so every one
// boots a fresh firmware; a TEST runs in the runner's process.
#pragma once
// The ground station's sequence and signing, not the firmware's: the library's own static
// helpers in each of its files, all on one channel status of its own (gcs_channel_status).
#define MAV_OWN_CHANNEL_STATUS
#define MAVLINK_GET_CHANNEL_STATUS
#define mavlink_get_channel_status gcs_channel_status
#include <stdint.h>
struct __mavlink_status *gcs_channel_status(uint8_t chan);  // mavlink_status_t, declared before the library
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <string>
#include <utility>
#include <vector>

#include "host.h"
#include "mav.h"

extern int g_fail_count;
extern const char *g_test;
#define CHECK(cond)                                                                        \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            g_fail_count++;                                                                \
            printf("  FAIL %s:%d: %s  [%s]\n", __FILE__, __LINE__, #cond, g_test);         \
        }                                                                                  \
    } while (0)
#define CHECK_NEAR(a, b, tol) CHECK(fabs((double)(a) - (double)(b)) <= (tol))

struct Reg {
    Reg(const char *name, void (*fn)(), bool fork);
};
#define TEST(name)                                   \
    static void name();                              \
    static Reg reg_##name(#name, name, false);       \
    static void name()
#define APP_TEST(name)                               \
    static void name();                              \
    static Reg reg_##name(#name, name, true);        \
    static void name()

// --- the ground station ---------------------------------------------------------------------
static const uint8_t GCS_SYS = 255, GCS_COMP = 190;
static const uint8_t OTHER_SYS = 245, OTHER_COMP = 190;  // a second station (MAVSDK's default ids)
static const char NO_NAME[16] = {0};  // param_id is char[16]: the pack functions copy all 16

struct Gcs {
    mavlink_status_t st;
    mavlink_message_t buf;
    size_t pos = 0;
    std::vector<mavlink_message_t> msgs;
    std::vector<uint64_t> times;  // host tick at which each message was complete
    Gcs();
    void send(const mavlink_message_t &m);
    void poll();
    std::vector<mavlink_message_t> of(uint32_t id, size_t from = 0) const;
    std::vector<std::string> texts(size_t from = 0) const;
    bool said(const std::string &s, size_t from = 0) const;
    bool said_prefix(const std::string &s, size_t from = 0) const;
};

extern Gcs *gcs;
extern bool gcs_heartbeats;
extern uint64_t next_gcs_hb_us;

// Run the firmware for ms milliseconds of its clock (loop every 100 us), the GCS heartbeating.
void run_ms(uint32_t ms);
void boot(bool sensors);
void command(uint16_t cmd, float p1 = 0, float p2 = 0);
void command_from(uint8_t sys, uint16_t cmd, float p1 = 0, float p2 = 0, float p3 = 0);
void manual(int16_t x, int16_t z, int16_t r);
void param_set(const char *name, float v);
int last_ack(uint16_t cmd);  // the result of the last COMMAND_ACK for cmd, -1 for none
bool armed_in_heartbeat();
float param_value(const char *name);  // read over the link (NaN when not answered)
// Every ENABLE change of the pins has its own SERVO_OUTPUT_RAW, stamped with the pin write
// and showing the pins as written.
void check_servo_reports(size_t from_msg);
// Contact safety over a log of PORTA writes: REVERSE never changes while its ENABLE is (or
// was, in the previous state) high; it changes only >= 20 ms after ENABLE fell; ENABLE
// rises only >= 10 ms after REVERSE last moved; one pin of a thruster per write.
void check_sequencing(const std::vector<std::pair<uint64_t, uint8_t>> &log);
