// Host tests of the firmware's logic units: relay bank, contacts, attitude filter, sensor
// conversions, SHA-256, the laws' pieces, failsafes, the parameter table, the scheduler.
#include "harness.h"

#include <stdlib.h>

#include "ahrs.h"
#include "control.h"
#include "failsafe.h"
#include "params.h"
#include "pgm.h"
#include "relays.h"
#include "scheduler.h"
#include "sensors.h"
#include "util.h"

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
