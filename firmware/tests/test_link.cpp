// Host tests of the firmware's side of the link: signing, HIL, what a connecting ground
// station asks, modes and the vehicle's identity, commands and their acknowledgements, message
// rates, parameter types, ALTITUDE.
#include "harness.h"

#include "ahrs.h"
#include "app.h"
#include "control.h"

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
        CHECK(caps & MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST);
        CHECK(!(caps & MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE));
        CHECK(caps & MAV_PROTOCOL_CAPABILITY_MISSION_INT);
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

APP_TEST(a_connecting_ground_station_gets_home_empty_mission_lists_and_no_fence_breach) {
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

static std::vector<mavlink_message_t> acks_to(uint8_t sys, uint16_t cmd, size_t from) {
    std::vector<mavlink_message_t> r;
    for (auto &a : gcs->of(MAVLINK_MSG_ID_COMMAND_ACK, from))
        if (mavlink_msg_command_ack_get_command(&a) == cmd && mavlink_msg_command_ack_get_target_system(&a) == sys)
            r.push_back(a);
    return r;
}

APP_TEST(each_ground_station_gets_its_own_command_acks_and_command_int_is_answered) {
    boot(true);
    size_t from = gcs->msgs.size();
    command_from(GCS_SYS, MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_AUTOPILOT_VERSION);
    command_from(OTHER_SYS, 31000);
    mavlink_message_t m;
    mavlink_msg_command_int_pack(OTHER_SYS, OTHER_COMP, &m, 1, 1, 0, MAV_CMD_DO_SET_MODE, 0, 0,
                                 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_STABILIZE, 0, 0, 0, 0, 0);
    gcs->send(m);
    run_ms(100);
    CHECK(acks_to(GCS_SYS, MAV_CMD_REQUEST_MESSAGE, from).size() == 1);
    CHECK(acks_to(OTHER_SYS, MAV_CMD_REQUEST_MESSAGE, from).empty());
    auto other = acks_to(OTHER_SYS, 31000, from);
    CHECK(other.size() == 1 && mavlink_msg_command_ack_get_result(&other[0]) == MAV_RESULT_UNSUPPORTED);
    if (!other.empty()) CHECK(mavlink_msg_command_ack_get_target_component(&other[0]) == GCS_COMP);
    auto by_int = acks_to(OTHER_SYS, MAV_CMD_DO_SET_MODE, from);
    CHECK(by_int.size() == 1 && mavlink_msg_command_ack_get_result(&by_int[0]) == MAV_RESULT_ACCEPTED);
    CHECK(gcs->said("Mode STABILIZE", from));
}

APP_TEST(the_heartbeat_says_ardusub_and_a_mode_request_must_name_an_ardusub_mode) {
    boot(true);
    run_ms(1100);
    auto hb = gcs->of(MAVLINK_MSG_ID_HEARTBEAT);
    CHECK(!hb.empty());
    if (!hb.empty()) {
        CHECK(mavlink_msg_heartbeat_get_type(&hb.back()) == MAV_TYPE_SUBMARINE);
        CHECK(mavlink_msg_heartbeat_get_autopilot(&hb.back()) == MAV_AUTOPILOT_ARDUPILOTMEGA);
    }
    size_t from = gcs->msgs.size();
    // MAVSDK's "hold" for a PX4 vehicle: main mode 4 (GUIDED's number here), sub mode 3.
    command(MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4);
    command_from(GCS_SYS, MAV_CMD_DO_SET_MODE, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_STABILIZE, 3);
    command_from(GCS_SYS, MAV_CMD_DO_SET_MODE, 0, MODE_STABILIZE, 0);  // no custom-mode flag
    mavlink_message_t m;
    mavlink_msg_set_mode_pack(GCS_SYS, GCS_COMP, &m, 1, 0, MODE_STABILIZE);
    gcs->send(m);
    run_ms(100);
    CHECK(gcs->said("Mode GUIDED refused: no position source", from));
    CHECK(gcs->said("Mode change refused: sub mode 3.0", from));
    CHECK(gcs->said("Mode change refused: base mode 0.0 not custom", from));
    CHECK(gcs->said("Mode change refused: base mode 0 not custom", from));
    for (auto &a : gcs->of(MAVLINK_MSG_ID_COMMAND_ACK, from)) CHECK(mavlink_msg_command_ack_get_result(&a) == MAV_RESULT_DENIED);
    AppView v;
    app_view(&v);
    CHECK(v.mode == MODE_MANUAL);
}

APP_TEST(message_rates_are_set_stopped_read_and_refused_in_words) {
    boot(true);
    run_ms(500);
    command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_ALTITUDE, 200000);  // 5 Hz
    command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_SCALED_IMU, -1);   // stopped
    run_ms(100);
    size_t from = gcs->msgs.size();
    run_ms(2000);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_ALTITUDE, from).size(), 10, 1);
    CHECK(gcs->of(MAVLINK_MSG_ID_SCALED_IMU, from).empty());
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_ATTITUDE, from).size(), 100, 3);
    from = gcs->msgs.size();
    command(MAV_CMD_GET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_ALTITUDE);
    command(MAV_CMD_GET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_SCALED_IMU);
    command(MAV_CMD_GET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_GPS_RAW_INT);
    command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_HEARTBEAT, 100000);
    command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_ATTITUDE, 5000);  // 200 Hz
    command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_GPS_RAW_INT, 100000);
    command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_SCALED_IMU, 0);  // its default again
    run_ms(200);
    auto iv = gcs->of(MAVLINK_MSG_ID_MESSAGE_INTERVAL, from);
    CHECK(iv.size() == 3);
    if (iv.size() == 3) {
        CHECK(mavlink_msg_message_interval_get_interval_us(&iv[0]) == 200000);
        CHECK(mavlink_msg_message_interval_get_interval_us(&iv[1]) == -1);
        CHECK(mavlink_msg_message_interval_get_interval_us(&iv[2]) == 0);
    }
    CHECK(gcs->said("HEARTBEAT stays at 1 Hz", from));
    CHECK(gcs->said("ATTITUDE at most 50 Hz", from));
    CHECK(gcs->said("Message 24 not available", from));
    CHECK(last_ack(MAV_CMD_SET_MESSAGE_INTERVAL) == MAV_RESULT_ACCEPTED);
    from = gcs->msgs.size();
    run_ms(1000);
    CHECK_NEAR(gcs->of(MAVLINK_MSG_ID_SCALED_IMU, from).size(), 50, 2);
}

APP_TEST(parameters_travel_with_their_true_type_c_cast) {
    boot(false);
    size_t from = gcs->msgs.size();
    param_value("FS_GCS_ENABLE");
    param_value("FS_GCS_TIMEOUT");
    param_value("RLY_OPS_P_EN");
    auto pv = gcs->of(MAVLINK_MSG_ID_PARAM_VALUE, from);
    CHECK(pv.size() == 3);
    if (pv.size() == 3) {
        CHECK(mavlink_msg_param_value_get_param_type(&pv[0]) == MAV_PARAM_TYPE_INT8);
        CHECK(mavlink_msg_param_value_get_param_value(&pv[0]) == 1.0f);  // the value, cast: not its bits
        CHECK(mavlink_msg_param_value_get_param_type(&pv[1]) == MAV_PARAM_TYPE_REAL32);
        CHECK(mavlink_msg_param_value_get_param_type(&pv[2]) == MAV_PARAM_TYPE_INT32);
    }
}

APP_TEST(altitude_reports_minus_the_depth_and_relative_to_home) {
    boot(true);
    run_ms(1000);
    auto alt = gcs->of(MAVLINK_MSG_ID_ALTITUDE);
    CHECK(!alt.empty());
    if (!alt.empty()) {
        float depth = depth_from_pressure_m(3999.8f);
        CHECK_NEAR(mavlink_msg_altitude_get_altitude_local(&alt.back()), -depth, 0.01);
        CHECK_NEAR(mavlink_msg_altitude_get_altitude_amsl(&alt.back()), -depth, 0.01);
        CHECK_NEAR(mavlink_msg_altitude_get_altitude_relative(&alt.back()), 0.0, 0.01);  // home: where it started
        CHECK(isnan(mavlink_msg_altitude_get_altitude_terrain(&alt.back())));
        CHECK(mavlink_msg_altitude_get_bottom_clearance(&alt.back()) == -1.0f);
    }
}


APP_TEST(mavlink_ftp_is_refused_at_once_to_its_sender) {
    boot(true);
    size_t from = gcs->msgs.size();
    uint8_t p[MAVLINK_MSG_FILE_TRANSFER_PROTOCOL_FIELD_PAYLOAD_LEN] = {0};
    p[0] = 0x34, p[1] = 0x12, p[3] = 4;  // seq 0x1234, OpenFileRO
    mavlink_message_t m;
    mavlink_msg_file_transfer_protocol_pack(OTHER_SYS, OTHER_COMP, &m, 0, 1, 1, p);
    gcs->send(m);
    p[3] = 128;  // an ACK: not answered
    mavlink_msg_file_transfer_protocol_pack(OTHER_SYS, OTHER_COMP, &m, 0, 1, 1, p);
    gcs->send(m);
    run_ms(50);
    auto naks = gcs->of(MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL, from);
    CHECK(naks.size() == 1);
    if (naks.empty()) return;
    mavlink_file_transfer_protocol_t f;
    mavlink_msg_file_transfer_protocol_decode(&naks[0], &f);
    CHECK(f.target_system == OTHER_SYS && f.target_component == OTHER_COMP);
    CHECK(f.payload[0] == 0x35 && f.payload[1] == 0x12);  // seq + 1
    CHECK(f.payload[3] == 129 && f.payload[4] == 1 && f.payload[5] == 4 && f.payload[12] == 7);
}
