// Host tests of the whole firmware on the host HAL: boot, telemetry, the pilot's input to
// the pins, failsafes, the parameter protocol, noise on the line, relay counters, loop figures.
#include "harness.h"

#include <stdlib.h>
#include <unistd.h>

#include "app.h"
#include "params.h"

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
