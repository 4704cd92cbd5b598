#include "harness.h"

#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include "app.h"

int g_fail_count;
const char *g_test;

mavlink_status_t *gcs_channel_status(uint8_t chan) {
    static mavlink_status_t status[MAVLINK_COMM_NUM_BUFFERS];
    return &status[chan];
}

namespace {
struct TestCase { const char *name; void (*fn)(); bool fork; };
std::vector<TestCase> &registry() {
    static std::vector<TestCase> r;
    return r;
}
}  // namespace

Reg::Reg(const char *n, void (*f)(), bool fork) { registry().push_back(TestCase{n, f, fork}); }

Gcs::Gcs() {
    memset(&st, 0, sizeof(st));
    memset(&buf, 0, sizeof(buf));
}

void Gcs::send(const mavlink_message_t &m) {
    uint8_t b[MAVLINK_MAX_PACKET_LEN];
    uint16_t n = mavlink_msg_to_send_buffer(b, &m);
    host::rx_push(b, n);
}

void Gcs::poll() {
    while (pos < host::out.size()) {
        uint8_t r = mavlink_frame_char_buffer(&buf, &st, host::out[pos++], 0, 0);
        if (r == MAVLINK_FRAMING_OK) {
            msgs.push_back(buf);
            times.push_back(host::t_ticks);
        }
    }
}

std::vector<mavlink_message_t> Gcs::of(uint32_t id, size_t from) const {
    std::vector<mavlink_message_t> r;
    for (size_t i = from; i < msgs.size(); i++)
        if (msgs[i].msgid == id) r.push_back(msgs[i]);
    return r;
}

std::vector<std::string> Gcs::texts(size_t from) const {
    std::vector<std::string> r;
    for (auto &m : of(MAVLINK_MSG_ID_STATUSTEXT, from)) {
        char t[51] = {0};
        mavlink_msg_statustext_get_text(&m, t);
        r.push_back(t);
    }
    return r;
}

bool Gcs::said(const std::string &s, size_t from) const {
    for (auto &t : texts(from))
        if (t == s) return true;
    return false;
}

bool Gcs::said_prefix(const std::string &s, size_t from) const {
    for (auto &t : texts(from))
        if (t.compare(0, s.size(), s) == 0) return true;
    return false;
}

Gcs *gcs;
bool gcs_heartbeats = true;
uint64_t next_gcs_hb_us;

static void gcs_heartbeat() {
    mavlink_message_t m;
    mavlink_msg_heartbeat_pack(GCS_SYS, GCS_COMP, &m, MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE);
    gcs->send(m);
}

void run_ms(uint32_t ms) {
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

void boot(bool sensors) {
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

void check_servo_reports(size_t from_msg) {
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

void command(uint16_t cmd, float p1, float p2) {
    mavlink_message_t m;
    mavlink_msg_command_long_pack(GCS_SYS, GCS_COMP, &m, 1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0);
    gcs->send(m);
}

void manual(int16_t x, int16_t z, int16_t r) {
    mavlink_message_t m;
    mavlink_msg_manual_control_pack(GCS_SYS, GCS_COMP, &m, 1, x, 0, z, r, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
    gcs->send(m);
}

void param_set(const char *name, float v) {
    mavlink_message_t m;
    char id[16] = {0};
    strncpy(id, name, sizeof(id));
    mavlink_msg_param_set_pack(GCS_SYS, GCS_COMP, &m, 1, 1, id, v, MAV_PARAM_TYPE_REAL32);
    gcs->send(m);
}

int last_ack(uint16_t cmd) {
    auto acks = gcs->of(MAVLINK_MSG_ID_COMMAND_ACK);
    for (size_t i = acks.size(); i-- > 0;)
        if (mavlink_msg_command_ack_get_command(&acks[i]) == cmd) return mavlink_msg_command_ack_get_result(&acks[i]);
    return -1;
}

bool armed_in_heartbeat() {
    auto hb = gcs->of(MAVLINK_MSG_ID_HEARTBEAT);
    return !hb.empty() && (mavlink_msg_heartbeat_get_base_mode(&hb.back()) & MAV_MODE_FLAG_SAFETY_ARMED);
}

float param_value(const char *name) {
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

void check_sequencing(const std::vector<std::pair<uint64_t, uint8_t>> &log) {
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

void command_from(uint8_t sys, uint16_t cmd, float p1, float p2, float p3) {
    mavlink_message_t m;
    mavlink_msg_command_long_pack(sys, GCS_COMP, &m, 1, 1, cmd, 0, p1, p2, p3, 0, 0, 0, 0);
    gcs->send(m);
}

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
