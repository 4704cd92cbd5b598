// Host tests of the mission microservice: upload, download, clear, refusals, one station at a time.
#include "harness.h"

#include "mission.h"

static mavlink_mission_item_int_t item(uint16_t seq, uint16_t cmd, int32_t x, int32_t y, float z, float p2) {
    mavlink_mission_item_int_t it;
    memset(&it, 0, sizeof(it));
    it.seq = seq;
    it.command = cmd;
    it.frame = MAV_FRAME_LOCAL_NED;
    it.x = x;
    it.y = y;
    it.z = z;
    it.param1 = 0.25f;
    it.param2 = p2;
    it.param3 = -1.5f;
    it.param4 = NAN;
    it.current = seq == 1;
    it.autocontinue = seq != 2;
    it.target_system = 1;
    it.target_component = 1;
    return it;
}

static std::vector<mavlink_mission_item_int_t> survey() {
    return {item(0, MAV_CMD_DO_CHANGE_SPEED, 0, 0, 0, 0.4f), item(1, MAV_CMD_NAV_WAYPOINT, 0, 0, 1.0f, 0.5f),
            item(2, MAV_CMD_NAV_WAYPOINT, 40000, 0, 1.2f, 0.5f), item(3, MAV_CMD_NAV_WAYPOINT, 40000, 20000, 1.2f, 0.5f)};
}

// Upload as a ground station does: COUNT, then each item the vehicle asks for; the final ACK's result.
static int upload(uint8_t sys, const std::vector<mavlink_mission_item_int_t> &items) {
    mavlink_message_t m;
    size_t from = gcs->msgs.size();
    mavlink_msg_mission_count_pack(sys, GCS_COMP, &m, 1, 1, (uint16_t)items.size(), 0);
    gcs->send(m);
    for (int round = 0; round < 200; round++) {
        run_ms(10);
        for (auto &r : gcs->of(MAVLINK_MSG_ID_MISSION_ACK, from))
            if (mavlink_msg_mission_ack_get_target_system(&r) == sys) return mavlink_msg_mission_ack_get_type(&r);
        auto reqs = gcs->of(MAVLINK_MSG_ID_MISSION_REQUEST_INT, from);
        if (reqs.empty()) continue;
        from = gcs->msgs.size();
        const mavlink_message_t &q = reqs.back();
        CHECK(mavlink_msg_mission_request_int_get_target_system(&q) == sys);
        uint16_t seq = mavlink_msg_mission_request_int_get_seq(&q);
        if (seq >= items.size()) return -2;
        mavlink_msg_mission_item_int_encode(sys, GCS_COMP, &m, &items[seq]);
        gcs->send(m);
    }
    return -1;
}

static std::vector<mavlink_mission_item_int_t> download(uint8_t sys) {
    std::vector<mavlink_mission_item_int_t> got;
    mavlink_message_t m;
    size_t from = gcs->msgs.size();
    mavlink_msg_mission_request_list_pack(sys, GCS_COMP, &m, 1, 1, 0);
    gcs->send(m);
    run_ms(50);
    auto counts = gcs->of(MAVLINK_MSG_ID_MISSION_COUNT, from);
    CHECK(counts.size() == 1);
    if (counts.empty()) return got;
    CHECK(mavlink_msg_mission_count_get_target_system(&counts[0]) == sys);
    uint16_t n = mavlink_msg_mission_count_get_count(&counts[0]);
    for (uint16_t seq = 0; seq < n; seq++) {
        from = gcs->msgs.size();
        mavlink_msg_mission_request_int_pack(sys, GCS_COMP, &m, 1, 1, seq, 0);
        gcs->send(m);
        run_ms(30);
        auto items = gcs->of(MAVLINK_MSG_ID_MISSION_ITEM_INT, from);
        CHECK(items.size() == 1);
        if (items.empty()) return got;
        mavlink_mission_item_int_t it;
        mavlink_msg_mission_item_int_decode(&items[0], &it);
        got.push_back(it);
    }
    return got;
}

static bool same_bits(float a, float b) { return memcmp(&a, &b, sizeof(a)) == 0; }  // NaN too

// Every field of each item (the addressing is the transfer's, not the item's).
static bool same_items(const std::vector<mavlink_mission_item_int_t> &a, const std::vector<mavlink_mission_item_int_t> &b) {
    if (a.size() != b.size()) return false;
    for (size_t i = 0; i < a.size(); i++) {
        const mavlink_mission_item_int_t &x = a[i], &y = b[i];
        bool same = x.seq == y.seq && x.command == y.command && x.frame == y.frame && x.current == y.current &&
                    x.autocontinue == y.autocontinue && x.x == y.x && x.y == y.y && same_bits(x.z, y.z) &&
                    same_bits(x.param1, y.param1) && same_bits(x.param2, y.param2) && same_bits(x.param3, y.param3) &&
                    same_bits(x.param4, y.param4) && x.mission_type == y.mission_type;
        if (!same) return false;
    }
    return true;
}

APP_TEST(a_mission_comes_back_exactly_as_it_was_uploaded_and_is_cleared) {
    boot(true);
    auto sent = survey();
    CHECK(upload(OTHER_SYS, sent) == MAV_MISSION_ACCEPTED);
    CHECK(gcs->said("Mission: 3 waypoints, 6 m"));
    CHECK(same_items(download(GCS_SYS), sent));  // any station may download it, to itself
    mavlink_message_t m;
    size_t from = gcs->msgs.size();
    mavlink_msg_mission_clear_all_pack(OTHER_SYS, OTHER_COMP, &m, 1, 1, 0);
    gcs->send(m);
    run_ms(30);
    auto acks = gcs->of(MAVLINK_MSG_ID_MISSION_ACK, from);
    CHECK(acks.size() == 1 && mavlink_msg_mission_ack_get_type(&acks[0]) == MAV_MISSION_ACCEPTED);
    if (!acks.empty()) CHECK(mavlink_msg_mission_ack_get_target_system(&acks[0]) == OTHER_SYS);
    CHECK(download(GCS_SYS).empty());
}

APP_TEST(a_mission_the_vehicle_cannot_fly_is_refused_in_words_and_the_old_one_stays) {
    boot(true);
    auto good = survey();
    CHECK(upload(GCS_SYS, good) == MAV_MISSION_ACCEPTED);
    auto bad = survey();
    bad[2].frame = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    size_t from = gcs->msgs.size();
    CHECK(upload(GCS_SYS, bad) == MAV_MISSION_INVALID);
    // Cut at STATUSTEXT's 50 characters, as firmware_sim cuts it.
    CHECK(gcs->said("Mission refused: item 2: only local NED waypoints ", from));
    bad = survey();
    bad[0].param2 = 9.0f;
    CHECK(upload(GCS_SYS, bad) == MAV_MISSION_INVALID);
    CHECK(gcs->said("Mission refused: item 0: speed 9 m/s out of range", from));
    std::vector<mavlink_mission_item_int_t> too_many(MISSION_CAPACITY + 1, good[1]);
    for (size_t i = 0; i < too_many.size(); i++) too_many[i].seq = (uint16_t)i;
    CHECK(upload(GCS_SYS, too_many) == MAV_MISSION_NO_SPACE);
    CHECK(gcs->said("Mission refused: 17 items, room for 16", from));
    CHECK(same_items(download(GCS_SYS), good));
}

APP_TEST(one_upload_at_a_time_and_a_silent_station_is_given_up) {
    boot(true);
    mavlink_message_t m;
    size_t from = gcs->msgs.size();
    mavlink_msg_mission_count_pack(GCS_SYS, GCS_COMP, &m, 1, 1, 4, 0);  // then never sends an item
    gcs->send(m);
    run_ms(50);
    CHECK(upload(OTHER_SYS, survey()) == MAV_MISSION_DENIED);
    CHECK(gcs->said("Mission refused: 255/190 is uploading", from));
    run_ms(6000);
    auto reqs = gcs->of(MAVLINK_MSG_ID_MISSION_REQUEST_INT, from);
    CHECK(reqs.size() == 5);  // asked five times, a second apart
    CHECK(gcs->said("Mission upload abandoned: no item 0", from));
    CHECK(upload(OTHER_SYS, survey()) == MAV_MISSION_ACCEPTED);  // free again
    from = gcs->msgs.size();
    for (uint8_t type = 1; type < 3; type++) {  // no fence or rally points kept
        mavlink_msg_mission_count_pack(GCS_SYS, GCS_COMP, &m, 1, 1, 2, type);
        gcs->send(m);
    }
    run_ms(50);
    auto acks = gcs->of(MAVLINK_MSG_ID_MISSION_ACK, from);
    CHECK(acks.size() == 2);
    for (auto &a : acks) CHECK(mavlink_msg_mission_ack_get_type(&a) == MAV_MISSION_UNSUPPORTED);
}

