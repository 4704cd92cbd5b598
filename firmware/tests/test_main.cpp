// Host tests of the board firmware: the logic units, then the whole application on the
// host HAL, spoken to over MAVLink by a ground station built from the same generated
// library (its own translation unit, so its own parser and signing state). Each
// application test runs in a forked child, so every one boots a fresh firmware.
#define MAV_OWN_CHANNEL_STATUS  // the ground station's sequence and signing, not the firmware's
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include <string>
#include <vector>

#include "ahrs.h"
#include "app.h"
#include "control.h"
#include "failsafe.h"
#include "host.h"
#include "mav.h"
#include "params.h"
#include "pgm.h"
#include "relays.h"
#include "scheduler.h"
#include "sensors.h"
#include "util.h"

// --- a small test runner -------------------------------------------------------------------
static int g_fail_count;
static const char *g_test;
#define CHECK(cond)                                                                        \
    do {                                                                                   \
        if (!(cond)) {                                                                     \
            g_fail_count++;                                                                \
            printf("  FAIL %s:%d: %s  [%s]\n", __FILE__, __LINE__, #cond, g_test);         \
        }                                                                                  \
    } while (0)
#define CHECK_NEAR(a, b, tol) CHECK(fabs((double)(a) - (double)(b)) <= (tol))

struct TestCase { const char *name; void (*fn)(); bool fork; };
static std::vector<TestCase> &registry() {
    static std::vector<TestCase> r;
    return r;
}
struct Reg {
    Reg(const char *n, void (*f)(), bool fork) { registry().push_back(TestCase{n, f, fork}); }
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
static const char NO_NAME[16] = {0};  // param_id is char[16]: the pack functions copy all 16

struct Gcs {
    mavlink_status_t st;
    mavlink_message_t buf;
    size_t pos = 0;
    std::vector<mavlink_message_t> msgs;
    std::vector<uint64_t> times;  // host tick at which each message was complete
    Gcs() {
        memset(&st, 0, sizeof(st));
        memset(&buf, 0, sizeof(buf));
    }
    void send(const mavlink_message_t &m) {
        uint8_t b[MAVLINK_MAX_PACKET_LEN];
        uint16_t n = mavlink_msg_to_send_buffer(b, &m);
        host::rx_push(b, n);
    }
    void poll() {
        while (pos < host::out.size()) {
            uint8_t r = mavlink_frame_char_buffer(&buf, &st, host::out[pos++], 0, 0);
            if (r == MAVLINK_FRAMING_OK) {
                msgs.push_back(buf);
                times.push_back(host::t_ticks);
            }
        }
    }
    std::vector<mavlink_message_t> of(uint32_t id, size_t from = 0) const {
        std::vector<mavlink_message_t> r;
        for (size_t i = from; i < msgs.size(); i++)
            if (msgs[i].msgid == id) r.push_back(msgs[i]);
        return r;
    }
    std::vector<std::string> texts(size_t from = 0) const {
        std::vector<std::string> r;
        for (auto &m : of(MAVLINK_MSG_ID_STATUSTEXT, from)) {
            char t[51] = {0};
            mavlink_msg_statustext_get_text(&m, t);
            r.push_back(t);
        }
        return r;
    }
    bool said(const std::string &s, size_t from = 0) const {
        for (auto &t : texts(from))
            if (t == s) return true;
        return false;
    }
    bool said_prefix(const std::string &s, size_t from = 0) const {
        for (auto &t : texts(from))
            if (t.compare(0, s.size(), s) == 0) return true;
        return false;
    }
};

static Gcs *gcs;
static bool gcs_heartbeats = true;
static uint64_t next_gcs_hb_us;

static void gcs_heartbeat() {
    mavlink_message_t m;
    mavlink_msg_heartbeat_pack(GCS_SYS, GCS_COMP, &m, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE);
    gcs->send(m);
}

// Run the firmware for ms milliseconds of its clock (loop every 100 us), the GCS heartbeating.
static void run_ms(uint32_t ms) {
    for (uint32_t i = 0; i < ms * 10; i++) {
        host::advance_us(100);
        uint64_t now_us = host::t_ticks / 2;
        if (gcs_heartbeats && now_us >= next_gcs_hb_us) {
            gcs_heartbeat();
            next_gcs_hb_us = now_us + 1000000;
        }
        app_loop_once();
        gcs->poll();
    }
}

static void boot(bool sensors) {
    host::reset_all();
    host::mpu_on = host::ms_on = sensors;
    static Gcs g;
    g = Gcs();
    gcs = &g;
    gcs_heartbeats = true;
    next_gcs_hb_us = 0;
    app_setup();
    run_ms(300);
}

// Every ENABLE change of the pins has its own SERVO_OUTPUT_RAW, stamped with the pin write
// and showing the pins as written.
static void check_servo_reports(size_t from_msg) {
    std::vector<std::pair<uint32_t, uint8_t>> reports;  // (time_usec, levels as pins' EN bits)
    for (auto &s : gcs->of(MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, from_msg)) {
        uint16_t v[3] = {mavlink_msg_servo_output_raw_get_servo1_raw(&s), mavlink_msg_servo_output_raw_get_servo2_raw(&s),
                         mavlink_msg_servo_output_raw_get_servo3_raw(&s)};
        uint8_t en = 0;
        for (int i = 0; i < 3; i++) en |= (uint8_t)((v[i] != 1500) << (2 * i));
        reports.push_back(std::make_pair(mavlink_msg_servo_output_raw_get_time_usec(&s), en));
    }
    uint8_t prev = 0;
    int missing = 0;
    for (auto &e : host::porta_log) {
        uint8_t en_prev = prev & 0x15, en_now = e.second & 0x15;
        prev = e.second;
        if (en_prev == en_now) continue;
        uint32_t t_us = (uint32_t)(e.first / 2);
        bool found = false;
        for (auto &r : reports) found |= r.first == t_us && r.second == en_now;
        missing += !found;
    }
    CHECK(missing == 0);
}

static void command(uint16_t cmd, float p1 = 0, float p2 = 0) {
    mavlink_message_t m;
    mavlink_msg_command_long_pack(GCS_SYS, GCS_COMP, &m, 1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0);
    gcs->send(m);
}

static void manual(int16_t x, int16_t z, int16_t r) {
    mavlink_message_t m;
    mavlink_msg_manual_control_pack(GCS_SYS, GCS_COMP, &m, 1, x, 0, z, r, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
    gcs->send(m);
}

static void param_set(const char *name, float v) {
    mavlink_message_t m;
    char id[16] = {0};
    strncpy(id, name, sizeof(id));
    mavlink_msg_param_set_pack(GCS_SYS, GCS_COMP, &m, 1, 1, id, v, MAV_PARAM_TYPE_REAL32);
    gcs->send(m);
}

static int last_ack(uint16_t cmd) {
    auto acks = gcs->of(MAVLINK_MSG_ID_COMMAND_ACK);
    for (size_t i = acks.size(); i-- > 0;)
        if (mavlink_msg_command_ack_get_command(&acks[i]) == cmd) return mavlink_msg_command_ack_get_result(&acks[i]);
    return -1;
}

static bool armed_in_heartbeat() {
    auto hb = gcs->of(MAVLINK_MSG_ID_HEARTBEAT);
    return !hb.empty() && (mavlink_msg_heartbeat_get_base_mode(&hb.back()) & MAV_MODE_FLAG_SAFETY_ARMED);
}

static float param_value(const char *name) {
    mavlink_message_t m;
    char id[16] = {0};
    strncpy(id, name, sizeof(id));
    mavlink_msg_param_request_read_pack(GCS_SYS, GCS_COMP, &m, 1, 1, id, -1);
    size_t from = gcs->msgs.size();
    gcs->send(m);
    run_ms(30);
    for (auto &v : gcs->of(MAVLINK_MSG_ID_PARAM_VALUE, from)) {
        char id[17] = {0};
        mavlink_msg_param_value_get_param_id(&v, id);
        if (strcmp(id, name) == 0) return mavlink_msg_param_value_get_param_value(&v);
    }
    return NAN;
}

// Contact safety over a log of PORTA writes: REVERSE never changes while its ENABLE is (or
// was, in the previous state) high; it changes only >= 20 ms after ENABLE fell; ENABLE
// rises only >= 10 ms after REVERSE last moved; one pin of a thruster per write.
static void check_sequencing(const std::vector<std::pair<uint64_t, uint8_t>> &log) {
    uint8_t prev = 0;
    uint64_t en_low[3] = {0, 0, 0}, rev_t[3] = {0, 0, 0};
    bool have_en_low[3] = {false, false, false}, have_rev[3] = {false, false, false};
    for (auto &e : log) {
        for (int i = 0; i < 3; i++) {
            bool en0 = prev >> (2 * i) & 1, rev0 = prev >> (2 * i + 1) & 1;
            bool en1 = e.second >> (2 * i) & 1, rev1 = e.second >> (2 * i + 1) & 1;
            CHECK(!(en0 != en1 && rev0 != rev1));
            if (rev0 != rev1) {
                CHECK(!en0 && !en1);
                if (have_en_low[i]) CHECK(e.first - en_low[i] >= 2 * 20000);
                rev_t[i] = e.first;
                have_rev[i] = true;
            }
            if (en0 && !en1) {
                en_low[i] = e.first;
                have_en_low[i] = true;
            }
            if (!en0 && en1 && have_rev[i]) CHECK(e.first - rev_t[i] >= 2 * 10000);
        }
        prev = e.second;
    }
}

// =============================================================================================
// Units
// =============================================================================================

static RelayBank make_bank(uint8_t mode) {
    RelayBank b;
    b.reset();
    b.cfg.mode = mode;
    b.cfg.dwell_s = 0.05f;
    b.cfg.on_thr = 0.5f;
    b.cfg.off_thr = 0.25f;
    b.cfg.cycle_s = 0.2f;
    return b;
}

TEST(time_proportioning_delivers_the_demand_on_average_and_respects_the_dwell) {
    const float demands_to_try[] = {0.3f, -0.7f, 0.05f, 0.5f};
    for (float want : demands_to_try) {
        RelayBank b = make_bank(RELAY_PROPORTIONAL);
        float d[3] = {want, -want, 0.0f};
        double sum = 0;
        uint32_t last_change = 0;
        int8_t last = 0;
        uint32_t min_gap = 1000000;
        int n = 0;
        for (uint32_t t = 0; t < 60000; t += 5) {
            b.command(t, d);
            if (b.level(0) != last) {
                if (n > 0) min_gap = t - last_change < min_gap ? t - last_change : min_gap;
                last_change = t;
                last = b.level(0);
                n++;
            }
            if (t >= 10000) sum += b.level(0);
        }
        CHECK_NEAR(sum / 10000.0, want, 0.02);
        CHECK(min_gap >= 50);
        CHECK(b.level(2) == 0);
    }
}

TEST(synchronous_mode_shares_one_cycle_delivers_the_demand_and_stays_in_budget) {
    RelayBank b;
    b.cfg.mode = RELAY_SYNCHRONOUS;
    b.cfg.dwell_s = 0.05f;
    b.cfg.on_thr = 0.5f;
    b.cfg.off_thr = 0.25f;
    b.cfg.cycle_s = 1.2f;
    b.cfg.budget = RelayBudget{true, true, 100000.0f / 36000.0f, 100000.0f / 36000.0f, 60.0f};
    b.reset();
    float d[3] = {0.3f, 0.3f, -0.02f};
    double sum[3] = {0, 0, 0};
    uint32_t ups = 0;
    int8_t prev = 0;
    bool together = true;
    for (uint32_t t = 0; t < 120000; t += 5) {
        b.command(t, d);
        together &= b.level(0) == b.level(1);  // port and starboard switch together
        for (int i = 0; i < 3; i++) sum[i] += b.level(i);
        ups += prev == 0 && b.level(0) != 0;
        prev = b.level(0);
    }
    CHECK(together);
    CHECK_NEAR(sum[0] / 24000.0, 0.3, 0.01);
    CHECK_NEAR(sum[2] / 24000.0, -0.02, 0.01);  // short pulses owed and paid back later
    CHECK(ups <= 101);                           // one pick-up a 1.2 s cycle at most
}

TEST(full_demands_give_full_levels_and_nan_gives_off) {
    RelayBank b = make_bank(RELAY_PROPORTIONAL);
    float d[3] = {1.0f, -1.0f, NAN};
    b.command(0, d);
    CHECK(b.level(0) == 1 && b.level(1) == -1 && b.level(2) == 0);
    float d2[3] = {5.0f, -7.0f, INFINITY};
    b.command(100, d2);
    CHECK(b.level(0) == 1 && b.level(1) == -1 && b.level(2) == 0);
}

TEST(threshold_mode_switches_with_hysteresis) {
    RelayBank b = make_bank(RELAY_THRESHOLD);
    float d[3] = {0.4f, 0, 0};
    b.command(0, d);
    CHECK(b.level(0) == 0);
    d[0] = 0.5f;
    b.command(100, d);
    CHECK(b.level(0) == 1);
    d[0] = 0.3f;  // between off and on: stays on
    b.command(200, d);
    CHECK(b.level(0) == 1);
    d[0] = 0.2f;
    b.command(300, d);
    CHECK(b.level(0) == 0);
    d[0] = -0.9f;
    b.command(400, d);
    CHECK(b.level(0) == -1);
    d[0] = 0.9f;  // sign change: straight to the other side
    b.command(410, d);
    CHECK(b.level(0) == -1);  // within the 50 ms dwell
    b.command(450, d);
    CHECK(b.level(0) == 1);
}

TEST(force_off_drops_every_level) {
    RelayBank b = make_bank(RELAY_PROPORTIONAL);
    float d[3] = {1, -1, 1};
    b.command(0, d);
    b.force_off(1);
    CHECK(b.level(0) == 0 && b.level(1) == 0 && b.level(2) == 0);
}

TEST(contacts_reverse_only_after_the_dead_time_and_settle) {
    Contacts c;
    memset(c.ops, 0, sizeof(c.ops));
    c.reset(1000000);
    int8_t fwd[3] = {1, 0, 0}, rev[3] = {-1, 0, 0}, off[3] = {0, 0, 0};
    std::vector<std::pair<uint64_t, uint8_t>> log;
    uint32_t t = 1000000;
    auto step = [&](const int8_t *lv, int n) {
        for (int i = 0; i < n; i++, t += 5000) {
            c.step(t, lv, false);
            uint8_t p = c.porta();
            if (log.empty() || log.back().second != p) log.push_back(std::make_pair((uint64_t)t * 2, p));
        }
    };
    step(fwd, 1);
    CHECK(c.en[0] && !c.rev[0]);  // off -> forward at once
    CHECK(c.servo_us(0) == 1900);
    step(rev, 1);
    CHECK(!c.en[0] && !c.rev[0]);  // ENABLE first
    step(rev, 3);                   // 15 ms: REVERSE must still wait
    CHECK(!c.rev[0]);
    step(rev, 2);
    CHECK(c.rev[0] && !c.en[0]);
    step(rev, 3);
    CHECK(c.en[0] && c.rev[0] && c.servo_us(0) == 1100);
    step(off, 10);
    CHECK(!c.en[0] && !c.rev[0] && c.all_low());
    check_sequencing(log);
    CHECK(c.ops[0] == 4 && c.ops[1] == 2);  // EN: up, down, up, down; REV: up, down
}

TEST(contacts_stay_safe_under_random_level_sequences) {
    srand(7);
    Contacts c;
    memset(c.ops, 0, sizeof(c.ops));
    c.reset(0);
    std::vector<std::pair<uint64_t, uint8_t>> log;
    int8_t lv[3] = {0, 0, 0};
    uint32_t changes = 0;
    uint8_t prev = 0;
    for (uint32_t t = 5000; t < 200000000; t += 1000 + rand() % 9000) {  // any tick timing
        if (rand() % 7 == 0)
            for (int i = 0; i < 3; i++) lv[i] = (int8_t)(rand() % 3 - 1);
        c.step(t, lv, rand() % 2);
        uint8_t p = c.porta() & 0x3F;
        if (p != prev) {
            log.push_back(std::make_pair((uint64_t)t * 2, p));
            changes += __builtin_popcount(p ^ prev);
            prev = p;
        }
    }
    check_sequencing(log);
    uint32_t ops = 0;
    for (int i = 0; i < 6; i++) ops += c.ops[i];
    CHECK(ops == changes && ops > 1000);
}

TEST(attitude_filter_levels_and_heads_from_the_magnetometer) {
    Ahrs a;
    a.reset();
    a.tau_s = 0.5f;
    a.declination_rad = atan2f(0.05f, 0.18f);
    // Heading 0.5 rad, level: the model's field seen in body axes.
    float y = 0.5f;
    Vec3 f = {0, 0, -9.80665f};
    Vec3 m = {cosf(y) * 0.18f + sinf(y) * 0.05f, -sinf(y) * 0.18f + cosf(y) * 0.05f, -0.55f};
    Vec3 g = {0, 0, 0};
    for (int i = 0; i < 100; i++) a.update(0.01f, f, g, m, true);
    CHECK_NEAR(a.roll, 0, 1e-4);
    CHECK_NEAR(a.pitch, 0, 1e-4);
    CHECK_NEAR(a.yaw, 0.5, 1e-3);
    // A 20 deg roll seen by the accelerometer pulls the filter within a few tau.
    float r = 20 * PI_F / 180;
    Vec3 f2 = {0, -9.80665f * sinf(r), -9.80665f * cosf(r)};
    for (int i = 0; i < 300; i++) a.update(0.01f, f2, g, m, true);
    CHECK_NEAR(a.roll, r, 0.01);
    // Gyro integration: 0.5 rad/s yaw for 1 s without the magnetometer.
    Ahrs b;
    b.reset();
    b.tau_s = 0.5f;
    b.declination_rad = 0;
    Vec3 gz = {0, 0, 0.5f};
    for (int i = 0; i <= 100; i++) b.update(0.01f, f, gz, m, false);
    CHECK_NEAR(b.yaw, 0.5, 0.01);
}

TEST(ms5837_crc4_and_datasheet_compensation) {
    uint16_t prom[8] = {0, 34982, 36352, 20328, 22354, 26646, 26146, 0};
    uint8_t crc = ms5837_crc4(prom);
    prom[0] = (uint16_t)(crc << 12);
    CHECK(ms5837_crc4(prom) == crc);  // C0's own CRC bits do not enter the CRC
    prom[3] ^= 1;
    CHECK(ms5837_crc4(prom) != crc);
    prom[3] ^= 1;
    int32_t p, t;
    ms5837_compute(prom, 4958179, 6815414, &p, &t);
    CHECK(p == 39998);  // 3999.8 mbar (datasheet example)
    CHECK(t >= 1981 && t <= 1982);
}

TEST(sensor_axes_map_to_body_frd) {
    Vec3 a = mpu_to_body(100, 200, 300, 1.0f);
    CHECK(a.x == 100 && a.y == -200 && a.z == -300);
    float adj[3] = {1, 1, 1};
    Vec3 m = ak_to_body(1000, 2000, 3000, adj);
    CHECK_NEAR(m.x, 3.0, 1e-6);
    CHECK_NEAR(m.y, -1.5, 1e-6);
    CHECK_NEAR(m.z, 4.5, 1e-6);
}

static std::string sha_hex(const std::string &msg) {
    mavlink_sha256_ctx c;
    mavlink_sha256_init(&c);
    // In uneven pieces, as the signing feeds key, header, payload, CRC and link/timestamp.
    size_t pos = 0, piece = 1;
    while (pos < msg.size()) {
        size_t n = std::min(piece, msg.size() - pos);
        mavlink_sha256_update(&c, msg.data() + pos, (uint32_t)n);
        pos += n;
        piece = piece * 3 + 1;
    }
    uint8_t d[32];
    sha256_final(&c, d);
    char hex[65];
    for (int i = 0; i < 32; i++) snprintf(hex + 2 * i, 3, "%02x", d[i]);
    return hex;
}

TEST(sha256_gives_the_fips_180_digests) {
    CHECK(sha_hex("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    CHECK(sha_hex("") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    CHECK(sha_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
          "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    CHECK(sha_hex(std::string(1000, 'a')) == "41edece42d63e8d9bf515a9ba6932e1c20cbc9f5a5d134645adb5db1b9737ea3");
}

TEST(pid_boundary_layer_and_deadzone) {
    Pid p;
    p.g = PidGains{4.0f, 0.0f, 3.0f, 1.0f, 0.04f, 0.08f, 0.3f};
    p.reset();
    CHECK(p.update(0, 0.03f, 0.0f) == 0.0f);          // inside the boundary layer
    CHECK(p.update(5, 0.05f, 0.0f) == 0.0f);          // 4 * 0.01 below the deadzone
    CHECK_NEAR(p.update(10, 0.2f, 0.0f), 0.64, 1e-5); // 4 * (0.2 - 0.04)
    CHECK(p.update(15, 2.0f, 0.0f) == 1.0f);          // saturated
}

TEST(manual_mixing_as_firmware_sim) {
    Pilot p = {1000, 0, 1000, -500};
    float d[3];
    manual_demands(p, d);
    CHECK_NEAR(d[0], 0.5, 1e-6);
    CHECK_NEAR(d[1], 1.0, 1e-6);
    CHECK_NEAR(d[2], -1.0, 1e-6);  // z above 500 asks for up: negative vertical
}

TEST(failsafes_fire_once_and_clear) {
    Failsafes f;
    f.reset();
    FsConfig cfg = {true, 5.0f, true, 3.0f};
    FsEvent ev[2];
    CHECK(f.check(100000, false, true, cfg, ev) == 0);  // no GCS ever heard: nothing to lose
    f.gcs_heartbeat(0, ev);
    CHECK(f.check(4999, false, true, cfg, ev) == 0);
    CHECK(f.check(5000, false, true, cfg, ev) == 1 && ev[0].kind == FS_GCS && !ev[0].disarm);
    char t[51];
    fs_event_text(ev[0], t, sizeof(t));
    CHECK(std::string(t) == "GCS failsafe: no heartbeat for 5.0 s: was disarmed");
    CHECK(f.check(9000, false, true, cfg, ev) == 0);  // once per occurrence
    CHECK(f.gcs_heartbeat(9100, ev) == 1 && ev[0].kind == FS_GCS_CLEAR);
    f.armed(10000);
    CHECK(f.check(12999, true, true, cfg, ev) == 0);
    CHECK(f.check(13000, true, true, cfg, ev) == 1 && ev[0].kind == FS_PILOT && ev[0].disarm && ev[0].neutral);
    fs_event_text(ev[0], t, sizeof(t));
    CHECK(std::string(t) == "Pilot failsafe: no input 3.0 s: neutral, disarmed");
}

TEST(parameters_validate_like_firmware_sim) {
    host::reset_all();
    params_load();
    char why[51];
    int8_t dwell = param_find("RELAY_DWELL_S", 16);
    CHECK(dwell == P_RELAY_DWELL_S);
    CHECK(!param_set(P_RELAY_DWELL_S, 7.0f, why, sizeof(why)));
    CHECK(std::string(why) == "RELAY_DWELL_S=7 refused: range 0..5");
    CHECK(!param_set(P_FS_GCS_TIMEOUT, NAN, why, sizeof(why)));
    CHECK(std::string(why) == "FS_GCS_TIMEOUT=nan refused: not finite");
    CHECK(!param_set(P_FS_GCS_TIMEOUT, -INFINITY, why, sizeof(why)));
    CHECK(std::string(why) == "FS_GCS_TIMEOUT=-inf refused: not finite");
    CHECK(!param_set(P_FS_GCS_ENABLE, 0.5f, why, sizeof(why)));
    CHECK(std::string(why) == "FS_GCS_ENABLE=0.5 refused: not whole");
    CHECK(!param_set(P_RELAY_OFF_THR, 0.6f, why, sizeof(why)));
    CHECK(std::string(why) == "RELAY_OFF_THR=0.6 refused: > RELAY_ON_THR 0.5");
    CHECK(!param_set(P_RELAY_ON_THR, 0.2f, why, sizeof(why)));
    CHECK(std::string(why) == "RELAY_ON_THR=0.2 refused: < RELAY_OFF_THR 0.25");
    CHECK(!param_set(P_LOOP_MAX_US, 1.0f, why, sizeof(why)));
    CHECK(std::string(why) == "LOOP_MAX_US refused: read-only");
    CHECK(param_get(P_RELAY_DWELL_S) == 0.05f);
    CHECK(param_set(P_RELAY_DWELL_S, 0.1f, why, sizeof(why)));
    CHECK(param_get(P_RELAY_DWELL_S) == 0.1f);
    CHECK(param_find("NOPE", 16) == -1);
    char exact16[16];
    memcpy(exact16, "SURFACE_DEPTH_M", 15);
    exact16[15] = 'X';  // 16 characters, no NUL: not ours
    CHECK(param_find(exact16, 16) == -1);
    CHECK(param_find("SURFACE_DEPTH_M", 16) == P_SURFACE_DEPTH_M);
}

TEST(parameters_survive_a_power_cycle_and_a_bad_crc_loads_defaults) {
    host::reset_all();
    CHECK(params_load() == 1);  // erased EEPROM
    char why[51];
    CHECK(param_set(P_HDG_KP, 7.5f, why, sizeof(why)));
    for (int i = 0; i < 1000; i++) {  // the write-behind queue, one byte per 3.4 ms
        host::advance_us(1000);
        extern bool storage_task();
        storage_task();
    }
    params_defaults();
    CHECK(param_get(P_HDG_KP) == 4.0f);
    CHECK(params_load() == 0);
    CHECK(param_get(P_HDG_KP) == 7.5f);
    host::eeprom[10] ^= 0x40;  // a flipped bit
    CHECK(params_load() == 1);
    CHECK(param_get(P_HDG_KP) == 4.0f);
}

static bool quick_task(uint32_t) { return true; }
static bool slow_task(uint32_t) {
    host::advance_us(1500);  // a run of 1.5 ms against a 1 ms budget
    return true;
}
static bool idle_task(uint32_t) { return false; }

TEST(the_scheduler_runs_a_named_table_at_its_rates_and_reports_overruns_by_name) {
    host::reset_all();
    static const TaskDef defs[] PROGMEM = {
        TASK(quick_task, 0, 100, "fast"),
        TASK(slow_task, 10, 1000, "slow"),
        TASK(idle_task, 200, 100, "idle"),
    };
    TaskState state[3];
    Scheduler s;
    s.init(defs, state, 3, 0, 1000000);
    for (int i = 0; i < 10000; i++) {  // 1 s of passes, 100 us apart (the slow task adds its own time)
        host::advance_us(100);
        s.run_once();
    }
    char name[TASK_NAME_LEN];
    s.name(1, name);
    CHECK(std::string(name) == "slow");
    CHECK(s.budget_us(1) == 1000);
    CHECK(s.task(0).runs >= 9000);
    CHECK(s.task(1).runs >= 10 && s.task(1).runs <= 11);
    CHECK(s.task(2).runs == 0);  // never did work: never counted as a run
    CHECK(s.task(1).overruns == s.task(1).runs && s.task(0).overruns == 0);
    char text[51];
    s.format_max(text, sizeof(text), 0, 3);
    CHECK(std::string(text) == "Tmax us fast 0 slow 1500 idle 0");
    s.format_overruns(text, sizeof(text));
    char want[51];
    snprintf(want, sizeof(want), "Over budget slow %u", (unsigned)s.task(1).overruns);
    CHECK(std::string(text) == want);
    s.format_overruns(text, sizeof(text));
    CHECK(text[0] == 0);  // reported once
    s.clear_max();
    CHECK(s.task(1).max_us == 0);
}

// =============================================================================================
// The whole firmware on the host HAL
// =============================================================================================

APP_TEST(without_sensors_it_boots_heartbeats_says_what_is_missing_and_refuses_to_arm) {
    boot(false);
    run_ms(2500);
    CHECK(gcs->of(MAVLINK_MSG_ID_HEARTBEAT).size() >= 2);
    CHECK(gcs->said("ROV board 1.0 ready, reset: power-on"));
    CHECK(gcs->said("IMU missing: no MPU-9250 at 0x68"));
    CHECK(gcs->said("Magnetometer missing: no AK8963 at 0x0C"));
    CHECK(gcs->said("Depth sensor missing: no MS5837 at 0x76"));
    CHECK(gcs->of(MAVLINK_MSG_ID_ATTITUDE).empty());
    auto ss = gcs->of(MAVLINK_MSG_ID_SYS_STATUS);
    CHECK(!ss.empty());
    if (!ss.empty()) {
        uint32_t present = mavlink_msg_sys_status_get_onboard_control_sensors_present(&ss.back());
        CHECK(!(present & MAV_SYS_STATUS_SENSOR_3D_GYRO) && !(present & MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE));
        CHECK(mavlink_msg_sys_status_get_voltage_battery(&ss.back()) > 11500);
    }
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(50);
    CHECK(last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_DENIED);
    CHECK(gcs->said("Arm refused: IMU missing (MPU-9250)"));
    run_ms(11000);
    CHECK(gcs->texts().size() > 8);  // the missing sensors are repeated while disarmed
    CHECK(host::porta_log.empty() && host::porta == 0);
    CHECK(!armed_in_heartbeat());
}

APP_TEST(a_sensor_plugged_in_after_boot_is_found_within_ten_seconds_while_disarmed) {
    boot(false);
    host::mpu_on = host::ms_on = true;  // the cable fixed
    size_t from = gcs->msgs.size();
    run_ms(11000);
    CHECK(gcs->said("IMU MPU-9250 found", from));
    CHECK(gcs->said("Magnetometer AK8963 found", from));
    CHECK(gcs->said("Depth sensor MS5837-30BA found", from));
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(50);
    CHECK(last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_ACCEPTED);
}

APP_TEST(with_sensors_the_telemetry_plan_runs_at_its_rates) {
    host::reset_all();
    boot(true);
    host::yaw = 0.5f;
    run_ms(2000);
    size_t from = gcs->msgs.size();
    run_ms(2000);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_ATTITUDE, from).size(), 100, 3);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_SCALED_IMU, from).size(), 100, 3);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, from).size(), 100, 3);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_SCALED_PRESSURE2, from).size(), 20, 1);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_VFR_HUD, from).size(), 10, 1);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_HEARTBEAT, from).size(), 2, 1);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_SYS_STATUS, from).size(), 2, 1);
    AppView view;
    app_view(&view);
    CHECK(view.tx_skipped == 0 && view.replies_dropped == 0);
    auto att = gcs->of(MAVLINK_MSG_ID_ATTITUDE, from);
    if (!att.empty()) {
        CHECK_NEAR(mavlink_msg_attitude_get_roll(&att.back()), 0, 0.01);
        CHECK_NEAR(mavlink_msg_attitude_get_pitch(&att.back()), 0, 0.01);
        CHECK_NEAR(mavlink_msg_attitude_get_yaw(&att.back()), 0.5, 0.02);
    }
    auto imu = gcs->of(MAVLINK_MSG_ID_SCALED_IMU, from);
    if (!imu.empty()) CHECK_NEAR(mavlink_msg_scaled_imu_get_zacc(&imu.back()), -1000, 2);
    auto pr = gcs->of(MAVLINK_MSG_ID_SCALED_PRESSURE2, from);
    if (!pr.empty()) {
        CHECK_NEAR(mavlink_msg_scaled_pressure2_get_press_abs(&pr.back()), 3999.8, 0.01);
        CHECK_NEAR(mavlink_msg_scaled_pressure2_get_temperature(&pr.back()), 1982, 1);
    }
    auto ss = gcs->of(MAVLINK_MSG_ID_SYS_STATUS, from);
    if (!ss.empty()) {
        uint32_t want = MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL | MAV_SYS_STATUS_SENSOR_3D_MAG |
                        MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE;
        CHECK((mavlink_msg_sys_status_get_onboard_control_sensors_health(&ss.back()) & want) == want);
        CHECK(mavlink_msg_sys_status_get_errors_count1(&ss.back()) == 0);
    }
    CHECK(gcs->said("IMU MPU-9250 found") && gcs->said("Depth sensor MS5837-30BA found"));
}

APP_TEST(armed_manual_control_drives_the_pins_and_reversal_respects_the_dead_time) {
    boot(true);
    run_ms(500);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(50);
    CHECK(last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_ACCEPTED);
    CHECK(gcs->said("Armed in MANUAL"));
    for (int i = 0; i < 5; i++) {
        manual(1000, 500, 0);
        run_ms(100);
    }
    CHECK((host::porta & 0x3F) == 0x05);  // port and starboard ENABLE, forward
    auto sv = gcs->of(MAVLINK_MSG_ID_SERVO_OUTPUT_RAW);
    if (!sv.empty()) {
        CHECK(mavlink_msg_servo_output_raw_get_servo1_raw(&sv.back()) == 1900);
        CHECK(mavlink_msg_servo_output_raw_get_servo3_raw(&sv.back()) == 1500);
    }
    for (int i = 0; i < 5; i++) {
        manual(-1000, 1000, 0);  // full reverse and full up
        run_ms(100);
    }
    CHECK((host::porta & 0x3F) == 0x3F);  // all reverse (vertical: up = reverse thrust)
    sv = gcs->of(MAVLINK_MSG_ID_SERVO_OUTPUT_RAW);
    if (!sv.empty()) CHECK(mavlink_msg_servo_output_raw_get_servo2_raw(&sv.back()) == 1100);
    // Every SERVO_OUTPUT_RAW reports a state the pins were in.
    for (auto &s : sv) {
        uint16_t v[3] = {mavlink_msg_servo_output_raw_get_servo1_raw(&s), mavlink_msg_servo_output_raw_get_servo2_raw(&s),
                         mavlink_msg_servo_output_raw_get_servo3_raw(&s)};
        bool found = false;
        std::vector<uint8_t> states = {0};
        for (auto &e : host::porta_log) states.push_back(e.second);
        for (uint8_t p : states) {
            bool ok = true;
            for (int i = 0; i < 3; i++) {
                bool en = p >> (2 * i) & 1, rv = p >> (2 * i + 1) & 1;
                ok &= v[i] == (en ? (rv ? 1100 : 1900) : 1500);
            }
            found |= ok;
        }
        CHECK(found);
    }
    for (int i = 0; i < 30; i++) {  // partial demands: the relays switch often
        manual(400, 300, 150);
        run_ms(100);
    }
    size_t from = gcs->msgs.size();
    command(MAV_CMD_COMPONENT_ARM_DISARM, 0);
    run_ms(30);
    CHECK(host::porta == 0);
    check_servo_reports(0);
    CHECK(gcs->said("Disarmed by GCS", from));
    check_sequencing(host::porta_log);
    CHECK(param_value("RLY_OPS_P_EN") >= 6.0f);
    CHECK(param_value("RLY_OPS_P_REV") >= 2.0f);
}

APP_TEST(gcs_failsafe_disarms_after_five_seconds_without_heartbeat_and_clears) {
    boot(true);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(50);
    CHECK(armed_in_heartbeat() || last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_ACCEPTED);
    gcs_heartbeats = false;
    for (int i = 0; i < 70; i++) {
        manual(1000, 500, 0);
        run_ms(100);
    }
    CHECK(gcs->said("GCS failsafe: no heartbeat for 5.0 s: disarmed"));
    CHECK(host::porta == 0);
    auto hb = gcs->of(MAVLINK_MSG_ID_HEARTBEAT);
    if (!hb.empty()) CHECK(mavlink_msg_heartbeat_get_system_status(&hb.back()) == MAV_STATE_CRITICAL);
    gcs_heartbeats = true;
    next_gcs_hb_us = 0;
    run_ms(100);
    CHECK(gcs->said("GCS heartbeat back: GCS failsafe cleared"));
    check_sequencing(host::porta_log);
}

APP_TEST(pilot_failsafe_goes_neutral_and_disarms_after_three_seconds) {
    boot(true);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    manual(1000, 500, 0);
    run_ms(2900);
    CHECK(host::porta != 0);
    run_ms(200);
    CHECK(gcs->said("Pilot failsafe: no input 3.0 s: neutral, disarmed"));
    run_ms(30);
    CHECK(host::porta == 0);
    manual(0, 500, 0);
    run_ms(20);
    CHECK(gcs->said("Pilot input back: pilot failsafe cleared"));
}

APP_TEST(the_parameter_protocol_lists_sets_and_refuses_in_words) {
    boot(false);
    mavlink_message_t m;
    mavlink_msg_param_request_list_pack(GCS_SYS, GCS_COMP, &m, 1, 1);
    size_t from = gcs->msgs.size();
    gcs->send(m);
    run_ms(1500);
    auto pv = gcs->of(MAVLINK_MSG_ID_PARAM_VALUE, from);
    std::vector<bool> seen(P_COUNT, false);
    for (auto &v : pv) {
        CHECK(mavlink_msg_param_value_get_param_count(&v) == P_COUNT);
        uint16_t i = mavlink_msg_param_value_get_param_index(&v);
        if (i < P_COUNT) seen[i] = true;
    }
    for (int i = 0; i < P_COUNT; i++) CHECK(seen[i]);
    // A stream never crowds out the heartbeat.
    CHECK(!gcs->of(MAVLINK_MSG_ID_HEARTBEAT, from).empty());
    from = gcs->msgs.size();
    param_set("RELAY_DWELL_S", 7.0f);
    param_set("FS_PILOT_TIMEOUT", NAN);
    param_set("NOPE", 1.0f);
    param_set("RLY_OPS_V_EN", 5.0f);  // the board counts: read-only
    param_set("HDG_KP", 6.0f);
    run_ms(100);
    CHECK(gcs->said("RELAY_DWELL_S=7 refused: range 0..5", from));
    CHECK(gcs->said("FS_PILOT_TIMEOUT=nan refused: not finite", from));
    CHECK(gcs->said("unknown parameter NOPE", from));
    CHECK(gcs->said("RLY_OPS_V_EN refused: read-only", from));
    auto vals = gcs->of(MAVLINK_MSG_ID_PARAM_VALUE, from);
    CHECK(vals.size() == 4);  // the unknown one gets no PARAM_VALUE
    if (vals.size() == 4) {
        CHECK(mavlink_msg_param_value_get_param_value(&vals[0]) == 0.05f);  // the old value echoed
        CHECK(mavlink_msg_param_value_get_param_value(&vals[1]) == 3.0f);
        CHECK(mavlink_msg_param_value_get_param_value(&vals[3]) == 6.0f);
    }
    mavlink_msg_param_request_read_pack(GCS_SYS, GCS_COMP, &m, 1, 1, NO_NAME, 200);
    gcs->send(m);
    run_ms(30);
    CHECK(gcs->said("no parameter with index 200", from));
    CHECK(param_value("STACK_FREE_B") > 0);
}

APP_TEST(garbage_and_truncated_frames_change_nothing) {
    boot(true);
    srand(3);
    std::vector<uint8_t> junk(20000);
    for (auto &b : junk) b = (uint8_t)rand();
    // A valid ARM cut in half, and one with a flipped CRC byte, inside the noise.
    mavlink_message_t m;
    mavlink_msg_command_long_pack(GCS_SYS, GCS_COMP, &m, 1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0);
    uint8_t b[MAVLINK_MAX_PACKET_LEN];
    uint16_t n = mavlink_msg_to_send_buffer(b, &m);
    junk.insert(junk.begin() + 5000, b, b + n / 2);
    b[n - 1] ^= 0xFF;
    junk.insert(junk.begin() + 12000, b, b + n);
    for (size_t i = 0; i < junk.size(); i += 100) {
        host::rx_push(&junk[i], std::min<size_t>(100, junk.size() - i));
        run_ms(10);
    }
    run_ms(200);
    AppView v;
    app_view(&v);
    CHECK(!v.armed);
    CHECK(host::porta == 0);
    CHECK(v.crc_errors + v.unknown_ids > 0);
    CHECK(param_value("HDG_KP") == 4.0f);  // still answering
}

static mavlink_signing_t gcs_signing;
static mavlink_signing_streams_t gcs_streams;
static void gcs_sign_with(const uint8_t key[32], uint64_t ts) {
    memset(&gcs_signing, 0, sizeof(gcs_signing));
    memcpy(gcs_signing.secret_key, key, 32);
    gcs_signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    gcs_signing.timestamp = ts;
    mavlink_get_channel_status(MAVLINK_COMM_0)->signing = &gcs_signing;
    mavlink_get_channel_status(MAVLINK_COMM_0)->signing_streams = &gcs_streams;
}
static void gcs_unsigned() { mavlink_get_channel_status(MAVLINK_COMM_0)->signing = 0; }

APP_TEST(signing_refuses_unsigned_forged_and_replayed_commands) {
    boot(true);
    uint8_t key[32], other[32];
    for (int i = 0; i < 32; i++) key[i] = (uint8_t)(i * 7 + 1), other[i] = (uint8_t)(i * 5 + 2);
    uint64_t ts = 600000000000ull;  // ~2017 in 10 us units: any clock will do
    mavlink_message_t m;
    mavlink_msg_setup_signing_pack(GCS_SYS, GCS_COMP, &m, 1, 1, key, ts);
    gcs->send(m);
    run_ms(50);
    CHECK(gcs->said("Signing key set"));
    size_t from = gcs->msgs.size();
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);  // unsigned
    run_ms(1200);
    CHECK(!armed_in_heartbeat() && last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == -1);
    CHECK(gcs->said("Signing refused 1: unsigned COMMAND_LONG", from));
    CHECK(param_value("HDG_KP") == 4.0f);  // data requests may come unsigned
    // Signed with another key: refused; a huge forged timestamp must not lock us out.
    gcs_sign_with(other, ts + 1000000000000ull);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(1200);
    CHECK(!armed_in_heartbeat());
    CHECK(gcs->said("Signing refused 1: bad signature COMMAND_LONG", from));
    gcs_sign_with(key, ts + 100);
    mavlink_msg_command_long_pack(GCS_SYS, GCS_COMP, &m, 1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0);
    uint8_t captured[MAVLINK_MAX_PACKET_LEN];
    uint16_t n = mavlink_msg_to_send_buffer(captured, &m);
    host::rx_push(captured, n);
    manual(0, 500, 0);
    run_ms(100);
    CHECK(last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_ACCEPTED);
    AppView v;
    app_view(&v);
    CHECK(v.armed);
    mavlink_msg_command_long_pack(GCS_SYS, GCS_COMP, &m, 1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0);
    gcs->send(m);  // signed disarm
    run_ms(100);
    app_view(&v);
    CHECK(!v.armed);
    host::rx_push(captured, n);  // the captured arm again: a replay
    run_ms(1200);
    app_view(&v);
    CHECK(!v.armed);
    CHECK(gcs->said("Signing refused 1: replayed COMMAND_LONG", from));
    gcs_unsigned();
}

APP_TEST(hil_sensor_takes_over_and_is_announced_and_marked) {
    boot(false);
    size_t from = gcs->msgs.size();
    for (int i = 0; i < 100; i++) {
        mavlink_message_t m;
        mavlink_msg_hil_sensor_pack(GCS_SYS, GCS_COMP, &m, i * 20000ull, 0, 0, -9.80665f, 0, 0, 0.1f, 0.18f, 0.05f,
                                    -0.55f, 1013.25f + 98.1f, 0, 0, 21.5f, 0x1FFF, 0);
        gcs->send(m);
        run_ms(20);
    }
    CHECK(gcs->said("HIL: sensors from HIL_SENSOR", from));
    auto ss = gcs->of(MAVLINK_MSG_ID_SYS_STATUS, from);
    if (!ss.empty()) {
        CHECK(mavlink_msg_sys_status_get_errors_count1(&ss.back()) == 1);
        CHECK(mavlink_msg_sys_status_get_onboard_control_sensors_health(&ss.back()) & MAV_SYS_STATUS_SENSOR_3D_GYRO);
    }
    auto att = gcs->of(MAVLINK_MSG_ID_ATTITUDE, from);
    CHECK(att.size() > 50);
    auto pr = gcs->of(MAVLINK_MSG_ID_SCALED_PRESSURE2, from);
    if (!pr.empty()) CHECK_NEAR(mavlink_msg_scaled_pressure2_get_temperature(&pr.back()), 2150, 1);
    AppView v;
    app_view(&v);
    CHECK_NEAR(v.depth_m, 1.0, 0.01);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(20);
    CHECK(last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_ACCEPTED);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 0);
    run_ms(700);  // HIL_SENSOR stops
    CHECK(gcs->said("HIL_SENSOR lost: no sensors", from));
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    run_ms(20);
    CHECK(last_ack(MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_DENIED);
}

APP_TEST(connection_requests_and_unknown_commands_are_answered) {
    boot(false);
    command(MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_AUTOPILOT_VERSION);
    run_ms(50);
    CHECK(last_ack(MAV_CMD_REQUEST_MESSAGE) == MAV_RESULT_ACCEPTED);
    auto av = gcs->of(MAVLINK_MSG_ID_AUTOPILOT_VERSION);
    CHECK(av.size() == 1);
    if (!av.empty()) {
        uint64_t caps = mavlink_msg_autopilot_version_get_capabilities(&av[0]);
        CHECK(caps & MAV_PROTOCOL_CAPABILITY_MAVLINK2);
        CHECK(caps & MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT);
    }
    command(MAV_CMD_REQUEST_MESSAGE, 300);
    run_ms(50);
    CHECK(last_ack(MAV_CMD_REQUEST_MESSAGE) == MAV_RESULT_UNSUPPORTED);
    CHECK(gcs->said("Message 300 not available"));
    command(12345);
    command(12345);
    run_ms(50);
    CHECK(last_ack(12345) == MAV_RESULT_UNSUPPORTED);
    int n = 0;
    for (auto &t : gcs->texts()) n += t == "Command 12345 not supported";
    CHECK(n == 1);
}

APP_TEST(a_connecting_ground_station_gets_home_an_empty_mission_list_and_no_fence_breach) {
    boot(true);
    run_ms(1000);
    size_t from = gcs->msgs.size();
    command(MAV_CMD_GET_HOME_POSITION);
    command(MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_HOME_POSITION);
    mavlink_message_t m;
    for (uint8_t type = 0; type < 3; type++) {
        mavlink_msg_mission_request_list_pack(GCS_SYS, GCS_COMP, &m, 1, 1, type);
        gcs->send(m);
    }
    mavlink_msg_mission_count_pack(GCS_SYS, GCS_COMP, &m, 1, 1, 3, 0);  // an upload
    gcs->send(m);
    run_ms(1100);
    CHECK(last_ack(MAV_CMD_GET_HOME_POSITION) == MAV_RESULT_ACCEPTED);
    auto homes = gcs->of(MAVLINK_MSG_ID_HOME_POSITION, from);
    CHECK(homes.size() == 2);
    if (!homes.empty()) CHECK_NEAR(mavlink_msg_home_position_get_z(&homes[0]), depth_from_pressure_m(3999.8f), 0.01);
    auto counts = gcs->of(MAVLINK_MSG_ID_MISSION_COUNT, from);
    CHECK(counts.size() == 3);
    for (size_t i = 0; i < counts.size(); i++) {
        CHECK(mavlink_msg_mission_count_get_count(&counts[i]) == 0);
        CHECK(mavlink_msg_mission_count_get_mission_type(&counts[i]) == i);
        CHECK(mavlink_msg_mission_count_get_target_system(&counts[i]) == GCS_SYS);
    }
    auto acks = gcs->of(MAVLINK_MSG_ID_MISSION_ACK, from);
    CHECK(acks.size() == 1 && mavlink_msg_mission_ack_get_type(&acks[0]) == MAV_MISSION_DENIED);
    CHECK(gcs->said("Mission refused: no position source", from));
    auto ss = gcs->of(MAVLINK_MSG_ID_SYS_STATUS, from);
    CHECK(!ss.empty());
    if (!ss.empty()) {
        uint32_t p = mavlink_msg_sys_status_get_onboard_control_sensors_present(&ss.back());
        uint32_t e = mavlink_msg_sys_status_get_onboard_control_sensors_enabled(&ss.back());
        uint32_t h = mavlink_msg_sys_status_get_onboard_control_sensors_health(&ss.back());
        CHECK((p & e & ~h) == 0);  // nothing present and enabled is unhealthy
        CHECK(!(p & MAV_SYS_STATUS_GEOFENCE) && (h & MAV_SYS_STATUS_GEOFENCE));
        CHECK(h & MAV_SYS_STATUS_PREARM_CHECK);
    }
}

APP_TEST(modes_are_set_refused_or_unknown_in_words) {
    boot(true);
    mavlink_message_t m;
    mavlink_msg_set_mode_pack(GCS_SYS, GCS_COMP, &m, 1, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_STABILIZE);
    gcs->send(m);
    run_ms(1100);
    CHECK(gcs->said("Mode STABILIZE"));
    auto hb = gcs->of(MAVLINK_MSG_ID_HEARTBEAT);
    if (!hb.empty()) CHECK(mavlink_msg_heartbeat_get_custom_mode(&hb.back()) == MODE_STABILIZE);
    command(MAV_CMD_DO_SET_MODE, 1, MODE_AUTO);
    run_ms(30);
    CHECK(last_ack(MAV_CMD_DO_SET_MODE) == MAV_RESULT_DENIED);
    CHECK(gcs->said("Mode AUTO refused: no position source"));
    command(MAV_CMD_DO_SET_MODE, 1, 77);
    run_ms(30);
    CHECK(gcs->said("Mode change refused: unknown mode 77.0"));
    command(MAV_CMD_DO_SET_MODE, 1, MODE_ALT_HOLD);
    run_ms(30);
    CHECK(last_ack(MAV_CMD_DO_SET_MODE) == MAV_RESULT_ACCEPTED && gcs->said("Mode ALT_HOLD"));
    // ALT_HOLD armed at rest: the depth is held, no thruster needs to run.
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    for (int i = 0; i < 20; i++) {
        manual(0, 500, 0);
        run_ms(100);
    }
    CHECK(gcs->said("Armed in ALT_HOLD"));
    CHECK(host::porta == 0);
}

APP_TEST(lights_follow_do_set_relay_only_while_armed) {
    boot(true);
    command(MAV_CMD_DO_SET_RELAY, 0, 1);
    run_ms(30);
    CHECK(last_ack(MAV_CMD_DO_SET_RELAY) == MAV_RESULT_DENIED && gcs->said("Lights refused: disarmed"));
    CHECK(!(host::porta & 0x40));
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    manual(0, 500, 0);
    command(MAV_CMD_DO_SET_RELAY, 0, 1);
    run_ms(30);
    CHECK(last_ack(MAV_CMD_DO_SET_RELAY) == MAV_RESULT_ACCEPTED);
    CHECK(host::porta == 0x40);  // lights on, every thruster off
    command(MAV_CMD_DO_SET_RELAY, 3, 1);
    run_ms(30);
    CHECK(last_ack(MAV_CMD_DO_SET_RELAY) == MAV_RESULT_DENIED);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 0);
    run_ms(30);
    CHECK(host::porta == 0);  // disarm: lights off too
}

static const char *EEPROM_FILE = "/tmp/rov-firmware-host-test-eeprom.bin";

APP_TEST(relay_counters_are_saved_at_disarm_and_restored_after_a_power_cycle_step1) {
    boot(true);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1);
    for (int i = 0; i < 10; i++) {
        manual(i % 2 ? 1000 : -1000, 500, 0);
        run_ms(100);
    }
    command(MAV_CMD_COMPONENT_ARM_DISARM, 0);
    run_ms(1500);  // the write-behind queue drains
    float ops = param_value("RLY_OPS_P_EN");
    CHECK(ops >= 10.0f);
    FILE *f = fopen(EEPROM_FILE, "wb");
    if (f) {
        fwrite(host::eeprom, 1, sizeof(host::eeprom), f);
        fwrite(&ops, sizeof(ops), 1, f);
        fclose(f);
    }
}

APP_TEST(relay_counters_are_saved_at_disarm_and_restored_after_a_power_cycle_step2) {
    host::reset_all();
    float ops = -1;
    FILE *f = fopen(EEPROM_FILE, "rb");
    CHECK(f != 0);
    if (!f) return;
    CHECK(fread(host::eeprom, 1, sizeof(host::eeprom), f) == sizeof(host::eeprom));
    CHECK(fread(&ops, sizeof(ops), 1, f) == 1);
    fclose(f);
    unlink(EEPROM_FILE);
    host::mpu_on = host::ms_on = true;
    static Gcs g;
    gcs = &g;
    app_setup();
    run_ms(100);
    CHECK(gcs->said("Params loaded from EEPROM"));
    float got = param_value("RLY_OPS_P_EN");
    if (got != ops) printf("    ops saved %g, restored %g\n", ops, got);
    CHECK(got == ops);
    param_set("RLY_OPS_P_EN", 0);  // read-only: the lifetime count stays
    run_ms(50);
    CHECK(param_value("RLY_OPS_P_EN") == ops);
}

APP_TEST(the_loop_figures_are_reported) {
    boot(true);
    run_ms(31000);
    CHECK(gcs->said_prefix("Loop max "));
    // Each task by its name in the table, in table order (no time passes inside a task here).
    CHECK(gcs->said("Tmax us rx 0 ctl 0 imu 0 mag 0 baro 0"));
    CHECK(gcs->said("Tmax us adc 0 tel 0 out 0 ee 0 hk 0"));
    CHECK(!gcs->said_prefix("Over budget"));
    CHECK(param_value("LOOP_IDLE_PCT") >= 0.0f);
}

APP_TEST(noise_truncated_frames_and_bit_errors_lose_no_intact_request) {
    // tests/test_reliability_fuzz.py's stream, at the line's rate: garbage of 50..400 bytes,
    // a frame cut short three times in ten, then a PARAM_REQUEST_READ with bit errors at 1e-3.
    boot(false);
    srand(11);
    size_t from = gcs->msgs.size();
    int intact = 0;
    std::vector<uint8_t> stream;
    for (int k = 0; k < 400; k++) {
        int junk = 50 + rand() % 351;
        for (int i = 0; i < junk; i++) stream.push_back((uint8_t)rand());
        mavlink_message_t m;
        uint8_t b[MAVLINK_MAX_PACKET_LEN];
        if (rand() % 10 < 3) {
            mavlink_msg_param_request_read_pack(GCS_SYS, GCS_COMP, &m, 1, 1, NO_NAME, (int16_t)(k % P_COUNT));
            uint16_t n = mavlink_msg_to_send_buffer(b, &m);
            stream.insert(stream.end(), b, b + 2 + rand() % (n - 3));
        }
        mavlink_msg_param_request_read_pack(GCS_SYS, GCS_COMP, &m, 1, 1, NO_NAME, (int16_t)(k % P_COUNT));
        uint16_t n = mavlink_msg_to_send_buffer(b, &m);
        bool hit = false;
        for (uint16_t i = 0; i < n; i++)
            for (int bit = 0; bit < 8; bit++)
                if (rand() % 1000 == 0) {
                    b[i] ^= (uint8_t)(1 << bit);
                    hit = true;
                }
        intact += !hit;
        stream.insert(stream.end(), b, b + n);
    }
    for (size_t i = 0; i < stream.size(); i += 10) {  // 10 bytes a millisecond: 90 % of the line
        host::rx_push(&stream[i], std::min<size_t>(10, stream.size() - i));
        run_ms(1);
    }
    run_ms(1000);
    size_t replies = gcs->of(MAVLINK_MSG_ID_PARAM_VALUE, from).size();
    CHECK(intact > 250);
    CHECK(replies >= (size_t)(0.99 * intact));
    CHECK(replies <= (size_t)intact + 2);  // a damaged request is never taken for a real one
}

// --- main ---------------------------------------------------------------------------------

int main() {
    int passed = 0, failed = 0;
    for (auto &t : registry()) {
        g_test = t.name;
        bool ok;
        if (t.fork) {
            fflush(stdout);
            pid_t pid = fork();
            if (pid == 0) {
                g_fail_count = 0;
                t.fn();
                fflush(stdout);
                _exit(g_fail_count ? 1 : 0);
            }
            int status = 0;
            waitpid(pid, &status, 0);
            ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
            if (!ok && !WIFEXITED(status)) printf("  CRASH [%s] (signal %d)\n", t.name, WTERMSIG(status));
        } else {
            int before = g_fail_count;
            t.fn();
            ok = g_fail_count == before;
        }
        printf("%s %s\n", ok ? "ok  " : "FAIL", t.name);
        (ok ? passed : failed)++;
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
