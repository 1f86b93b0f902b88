// test_radio_v2.cpp: the radio schedule v2 layouts, the auth seam's room, slots and the plan.
#include <string.h>

#include "check.h"
#include "radio_timing.h"
#include "radio_v2.h"

using namespace daftc;
using namespace daftc::fw;
using namespace daftc::fw::v2;

namespace {

CommandUnit unit(uint8_t robot, int16_t l, int16_t r, uint16_t ctr) {
    CommandUnit u;
    u.robot = robot;
    u.duty_left = l;
    u.duty_right = r;
    u.flags = COMMAND_FLAG_ENABLE;
    u.expiry_ms = 200u;
    u.ctr_lo = ctr;
    memset(u.tag, 0, sizeof u.tag);
    return u;
}

// A COMMAND_BATCH payload: flags + 4 units (robot NO_ROBOT = unused).
void batch(uint8_t* p, uint8_t flags, const uint8_t* robots, uint16_t ctr) {
    p[0] = flags;
    for (uint8_t j = 0; j < BATCH_UNITS; ++j) {
        CommandUnit u = unit(robots[j], static_cast<int16_t>(10 + robots[j]), -20, ctr);
        uint8_t* o = p + 1 + j * UNIT_SIZE;
        unit_encode(u, o);
        if (robots[j] == NO_ROBOT) o[0] = NO_ROBOT;
    }
}

}  // namespace

TEST(v2_layout_has_room_for_the_auth_trailer) {
    // every authenticated unit ends with ctr_lo:u16 + tag:4 (the NOTES agreement) and still fits
    CHECK_EQ(AUTH_TRAILER, 6);
    CHECK_EQ(UNIT_SIZE, 14);
    CHECK_EQ(GROUP_MAX, 32);  // 4-byte header + 2 units: exactly one nRF24L01 payload
    CHECK(GROUP_MAX <= RADIO_MAX_PAYLOAD);
    CHECK_EQ(UPLINK_SIZE, 32);
    CHECK(UPLINK_SIZE <= RADIO_MAX_PAYLOAD);
    CHECK_EQ(BATCH_PAYLOAD, 57);
    CHECK(BATCH_PAYLOAD <= MAX_PAYLOAD);
    CHECK_EQ(TELEMETRY_V2_PAYLOAD, 31);
    // the trailer sits at the unit's end: ctr_lo at 8..9 (LE), tag at 10..13
    CommandUnit u = unit(3, -255, 255, 0xBEEF);
    u.tag[0] = 0xA1;
    u.tag[3] = 0xD4;
    uint8_t b[UNIT_SIZE];
    unit_encode(u, b);
    CHECK_EQ(b[8], 0xEF);
    CHECK_EQ(b[9], 0xBE);
    CHECK_EQ(b[10], 0xA1);
    CHECK_EQ(b[13], 0xD4);
}

TEST(v2_unit_golden_vector_and_round_trip) {
    // the same bytes are in protocol/vectors/radio_v2.json ("unit/robot3"), checked by the Python codec
    const uint8_t golden[UNIT_SIZE] = {0x03, 0x64, 0x00, 0x9C, 0xFF, 0x01, 0xC8, 0x00,
                                       0x2A, 0x00, 0x11, 0x22, 0x33, 0x44};
    CommandUnit u;
    CHECK_EQ(unit_decode(golden, &u), STATUS_OK);
    CHECK_EQ(u.robot, 3);
    CHECK_EQ(u.duty_left, 100);
    CHECK_EQ(u.duty_right, -100);
    CHECK_EQ(u.flags, COMMAND_FLAG_ENABLE);
    CHECK_EQ(u.expiry_ms, 200);
    CHECK_EQ(u.ctr_lo, 42);
    CHECK_EQ(u.tag[0], 0x11);
    CHECK_EQ(u.tag[3], 0x44);
    uint8_t back[UNIT_SIZE];
    unit_encode(u, back);
    CHECK(memcmp(back, golden, UNIT_SIZE) == 0);
}

TEST(v2_unit_out_of_range_is_refused) {
    uint8_t b[UNIT_SIZE];
    CommandUnit u = unit(3, 100, -100, 1);
    CommandUnit out;
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_OK);
    u.robot = 32;
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    u = unit(3, 256, 0, 1);
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    u = unit(3, 0, -256, 1);
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    u = unit(3, 0, 0, 1);
    u.flags = 0x04;
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    u = unit(3, 0, 0, 1);
    u.expiry_ms = 0;
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    u.expiry_ms = 1001;
    unit_encode(u, b);
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    b[0] = NO_ROBOT;
    CHECK_EQ(unit_decode(b, &out), STATUS_ERR_RANGE);
    CHECK_EQ(unit_decode(nullptr, &out), STATUS_ERR_BUFFER);
}

TEST(v2_null_auth_zero_tag_counter_and_replay) {
    NullAuth a;
    uint8_t b[UNIT_SIZE];
    uint32_t ctr = 0;
    unit_encode(unit(1, 0, 0, 5), b);
    CHECK_EQ(a.open(1, AUTH_DIR_DOWN, b, UNIT_SIZE, &ctr), AUTH_OK);
    CHECK_EQ(ctr, 5u);
    CHECK_EQ(a.open(1, AUTH_DIR_DOWN, b, UNIT_SIZE, &ctr), AUTH_REPLAY);  // same ctr again
    unit_encode(unit(1, 0, 0, 4), b);
    CHECK_EQ(a.open(1, AUTH_DIR_DOWN, b, UNIT_SIZE, &ctr), AUTH_REPLAY);  // older
    unit_encode(unit(1, 0, 0, 6), b);
    b[12] = 1;  // a non-zero tag byte: refused (the null seam only takes zero tags)
    CHECK_EQ(a.open(1, AUTH_DIR_DOWN, b, UNIT_SIZE, &ctr), AUTH_BAD_TAG);
    CHECK_EQ(a.open(1, AUTH_DIR_DOWN, b, 5, &ctr), AUTH_BAD_LEN);
    // the counter extends over the 16-bit wrap
    NullAuth w;
    unit_encode(unit(1, 0, 0, 0xFFF0), b);
    CHECK_EQ(w.open(1, AUTH_DIR_DOWN, b, UNIT_SIZE, &ctr), AUTH_OK);
    unit_encode(unit(1, 0, 0, 0x0003), b);
    CHECK_EQ(w.open(1, AUTH_DIR_DOWN, b, UNIT_SIZE, &ctr), AUTH_OK);
    CHECK_EQ(ctr, 0x10003u);
    // seal: ctr_lo counts up, tag zero, refuses a short buffer
    uint8_t up[UPLINK_COVERED + AUTH_TRAILER];
    memset(up, 0x55, sizeof up);
    CHECK_EQ(a.seal(1, AUTH_DIR_UP, up, UPLINK_COVERED, sizeof up), UPLINK_COVERED + AUTH_TRAILER);
    CHECK_EQ(up[UPLINK_COVERED], 1);
    CHECK_EQ(up[UPLINK_COVERED + 1], 0);
    CHECK_EQ(up[UPLINK_COVERED + 2], 0);
    CHECK_EQ(up[UPLINK_COVERED + 5], 0);
    CHECK_EQ(a.seal(1, AUTH_DIR_UP, up, UPLINK_COVERED, UPLINK_COVERED + 5), 0);
}

TEST(v2_group_find_units_slots_and_bad_bodies) {
    uint8_t units[2 * UNIT_SIZE];
    unit_encode(unit(4, 40, -40, 7), units);
    unit_encode(unit(9, 90, -90, 7), units + UNIT_SIZE);
    uint8_t pkt[GROUP_MAX];
    CHECK_EQ(group_pack(units, 2, 6, 1234, pkt), GROUP_MAX);
    CHECK_EQ(pkt[0], MSG_GROUP);
    GroupEntry e;
    CHECK_EQ(group_find(pkt, GROUP_MAX, 9, &e), STATUS_OK);
    CHECK_EQ(e.slot, 7);  // slot0 + its position
    CHECK_EQ(e.window_us, 1234);
    CHECK_EQ(e.unit.duty_left, 90);
    CHECK_EQ(e.offset, GROUP_HEADER + UNIT_SIZE);
    CHECK_EQ(group_find(pkt, GROUP_MAX, 4, &e), STATUS_OK);
    CHECK_EQ(e.slot, 6);
    CHECK_EQ(group_find(pkt, GROUP_MAX, 5, &e), STATUS_NEED_MORE);  // not for robot 5
    // a single-unit packet, no slot this tick
    CHECK_EQ(group_pack(units, 1, NO_SLOT, 0, pkt), GROUP_HEADER + UNIT_SIZE);
    CHECK_EQ(group_find(pkt, GROUP_HEADER + UNIT_SIZE, 4, &e), STATUS_OK);
    CHECK_EQ(e.slot, NO_SLOT);
    // bad bodies: empty, other id, every other length
    CHECK_EQ(group_find(pkt, 0, 4, &e), STATUS_ERR_LENGTH);
    for (uint8_t len = 1; len <= RADIO_MAX_PAYLOAD; ++len) {
        if (len == GROUP_HEADER + UNIT_SIZE || len == GROUP_MAX) continue;
        CHECK_EQ(group_find(pkt, len, 4, &e), STATUS_ERR_LENGTH);
    }
    pkt[0] = MSG_COMMAND;
    CHECK_EQ(group_find(pkt, GROUP_HEADER + UNIT_SIZE, 4, &e), STATUS_ERR_UNKNOWN_ID);
    // a unit of this robot out of range
    unit_encode(unit(4, 300, 0, 7), units);
    CHECK_EQ(group_pack(units, 1, 0, 0, pkt), GROUP_HEADER + UNIT_SIZE);
    CHECK_EQ(group_find(pkt, GROUP_HEADER + UNIT_SIZE, 4, &e), STATUS_ERR_RANGE);
    CHECK_EQ(group_pack(units, 0, 0, 0, pkt), 0);
    CHECK_EQ(group_pack(units, 3, 0, 0, pkt), 0);
}

TEST(v2_uplink_round_trip_and_checks) {
    NullAuth a;
    uint8_t tb[TELEMETRY_RADIO_BODY_SIZE];
    Telemetry t;
    memset(&t, 0, sizeof t);
    t.seq = 9;
    t.last_command_seq = 77;
    t.encoder_left = -5;
    size_t w = 0;
    CHECK_EQ(telemetry_radio_encode(t, tb, sizeof tb, &w), STATUS_OK);
    uint8_t up[RADIO_MAX_PAYLOAD];
    CHECK_EQ(uplink_pack(6, tb, static_cast<uint8_t>(w), 3u, a, up, sizeof up), UPLINK_SIZE);
    CHECK_EQ(up[0], MSG_UPLINK);
    CHECK_EQ(up[1], 6);
    CHECK(memcmp(up + 2, tb + 1, TELEMETRY_FIELDS) == 0);
    CHECK_EQ(up[2 + TELEMETRY_FIELDS], 3);  // auth_failures, covered by the tag
    uint8_t payload[TELEMETRY_V2_PAYLOAD];
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE, 6, payload, sizeof payload), STATUS_OK);
    CHECK(memcmp(payload, up + 1, TELEMETRY_V2_PAYLOAD) == 0);
    // the slot's owner is robot 6: another robot's UPLINK in it is refused
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE, 7, payload, sizeof payload), STATUS_ERR_RANGE);
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE - 1, 6, payload, sizeof payload), STATUS_ERR_LENGTH);
    CHECK_EQ(uplink_to_serial(up, 0, 6, payload, sizeof payload), STATUS_ERR_LENGTH);
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE, 6, payload, TELEMETRY_V2_PAYLOAD - 1),
             STATUS_ERR_BUFFER);
    up[0] = MSG_TELEMETRY;
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE, 6, payload, sizeof payload), STATUS_ERR_UNKNOWN_ID);
    up[0] = MSG_UPLINK;
    up[2 + 22] = 0x80;  // TELEMETRY.status: an undefined bit -> out of range
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE, 6, payload, sizeof payload), STATUS_ERR_RANGE);
    // the robot refuses to pack anything but a TELEMETRY radio body, or into a short buffer
    CHECK_EQ(uplink_pack(6, tb, static_cast<uint8_t>(w - 1), 0u, a, up, sizeof up), 0);
    CHECK_EQ(uplink_pack(6, tb, static_cast<uint8_t>(w), 0u, a, up, UPLINK_SIZE - 1), 0);
}

TEST(v2_plan_16_robots_fit_a_10ms_tick) {
    const TickPlan p = plan_tick(16, DATA_RATE_RATE_2MBPS, 10000u);
    CHECK_EQ(p.batches, 4);
    CHECK_EQ(p.packets, 8);
    CHECK_EQ(p.slots, 16);
    CHECK(p.used_us <= 10000u);
    CHECK_EQ(p.telemetry_us, 16u * SLOT_US);
    // the GROUP packets' air time (streamed) is well inside the command phase
    CHECK(p.group_air_us < p.command_phase_us);
    METRIC("used_us_16", p.used_us);
    METRIC("command_phase_us_16", p.command_phase_us);
    METRIC("group_air_us_16", p.group_air_us);
    // a slot carries an UPLINK with its guard at 2 Mbps
    CHECK(radio_air_us(DATA_RATE_RATE_2MBPS, UPLINK_SIZE) + 100u < SLOT_US);
    // a shorter tick: fewer slots, an even number (they rotate by GROUP packet)
    const TickPlan q = plan_tick(16, DATA_RATE_RATE_2MBPS, 5000u);
    CHECK(q.slots < 16);
    CHECK_EQ(q.slots % 2, 0);
    CHECK(q.used_us <= 5000u);
    const TickPlan z = plan_tick(0, DATA_RATE_RATE_2MBPS, 10000u);
    CHECK_EQ(z.slots, 0);
    CHECK_EQ(z.packets, 0);
}

TEST(v2_slots_rotate_fairly_when_they_do_not_fit) {
    // 16 robots = 8 packets, 6 slots (3 packets) per tick: over 8 ticks every packet gets 3
    uint8_t got[8] = {0};
    for (uint8_t rot = 0; rot < 8; ++rot) {
        uint8_t with_slot = 0;
        for (uint8_t p = 0; p < 8; ++p) {
            const uint8_t s = packet_slot0(p, 8, rot, 6);
            if (s != NO_SLOT) {
                CHECK(s + 1u < 6u);
                ++got[p];
                ++with_slot;
            }
        }
        CHECK_EQ(with_slot, 3);
    }
    for (uint8_t p = 0; p < 8; ++p) CHECK_EQ(got[p], 3);
    CHECK_EQ(packet_slot0(8, 8, 0, 16), NO_SLOT);
    CHECK_EQ(packet_slot0(0, 0, 0, 16), NO_SLOT);
    // the one-division form is the rotation formula for every packet count, rotation, slot count
    for (int packets = 1; packets <= 255; packets += (packets < 20 ? 1 : 37)) {
        for (int rot = 0; rot < 256; ++rot) {
            for (int p = 0; p < packets; ++p) {
                const int k = (p + packets - rot % packets) % packets;
                const int s = k * UNITS_PER_GROUP;
                for (int slots = 0; slots <= 32; slots += 5) {
                    const uint8_t want = s < slots ? static_cast<uint8_t>(s) : NO_SLOT;
                    const uint8_t got_s = packet_slot0(static_cast<uint8_t>(p),
                                                       static_cast<uint8_t>(packets),
                                                       static_cast<uint8_t>(rot),
                                                       static_cast<uint8_t>(slots));
                    if (got_s != want) {
                        CHECK_EQ(got_s, want);
                        return;
                    }
                }
            }
        }
    }
}

TEST(v2_tick_assembler_relays_batches_and_assigns_slots) {
    TickAssembler t;
    const TickPlan plan = plan_tick(16, DATA_RATE_RATE_2MBPS, 10000u);
    t.reset(1000u, 16, plan.slots);
    uint8_t out[4][GROUP_MAX];
    uint8_t lens[4];
    uint16_t last_window = 0xFFFF;
    for (uint8_t b = 0; b < 4; ++b) {
        uint8_t robots[4];
        for (uint8_t j = 0; j < 4; ++j) robots[j] = static_cast<uint8_t>(4 * b + j);
        uint8_t p[BATCH_PAYLOAD];
        batch(p, b == 0 ? BATCH_FIRST : 0u, robots, 100);
        const uint32_t now = 1000u + b * BATCH_FRAME_US;
        CHECK_EQ(t.add_batch(p, now, out, lens, 4), 2);
        for (uint8_t k = 0; k < 2; ++k) {
            CHECK_EQ(lens[k], GROUP_MAX);
            GroupEntry e;
            const uint8_t r = static_cast<uint8_t>(4 * b + 2 * k + 1);
            CHECK_EQ(group_find(out[k], lens[k], r, &e), STATUS_OK);
            CHECK_EQ(e.slot, r);  // robots in order get slots in order
            CHECK_EQ(e.unit.duty_left, 10 + r);
            CHECK(e.window_us < last_window);  // later packets: closer to the window
            last_window = e.window_us;
            // where the robot computes its slot: same instant for every robot of the tick
            const uint32_t end = now + RELAY_US -
                                 (1u - k) * radio_air_us(DATA_RATE_RATE_2MBPS, GROUP_MAX);
            CHECK_EQ(slot_start_us(end, e.window_us, 0), t.window_start_us());
        }
    }
    CHECK_EQ(t.units(), 16);
    CHECK_EQ(t.packets(), 8);
    for (uint8_t s = 0; s < 16; ++s) CHECK_EQ(t.slot_robot(s), s);
    CHECK_EQ(t.slot_robot(16), NO_ROBOT);
    CHECK_EQ(t.slot_robot(200), NO_ROBOT);
}

TEST(v2_tick_assembler_skips_holes_and_late_batches_get_no_slot) {
    TickAssembler t;
    t.reset(0u, 3, 3);
    uint8_t out[4][GROUP_MAX];
    uint8_t lens[4];
    const uint8_t robots[4] = {NO_ROBOT, 2, NO_ROBOT, 5};
    uint8_t p[BATCH_PAYLOAD];
    batch(p, BATCH_FIRST, robots, 1);
    CHECK_EQ(t.add_batch(p, 0u, out, lens, 4), 1);  // two units, one packet
    GroupEntry e;
    CHECK_EQ(group_find(out[0], lens[0], 2, &e), STATUS_OK);
    CHECK_EQ(e.slot, 0);
    CHECK_EQ(group_find(out[0], lens[0], 5, &e), STATUS_OK);
    CHECK_EQ(e.slot, 1);
    // a batch arriving after the window has started: its robots get commands, not slots
    const uint8_t late[4] = {7, NO_ROBOT, NO_ROBOT, NO_ROBOT};
    batch(p, 0u, late, 1);
    CHECK_EQ(t.add_batch(p, t.window_start_us() + 50u, out, lens, 4), 1);
    CHECK_EQ(lens[0], GROUP_HEADER + UNIT_SIZE);
    CHECK_EQ(group_find(out[0], lens[0], 7, &e), STATUS_OK);
    CHECK_EQ(e.slot, NO_SLOT);
    CHECK_EQ(t.slot_robot(2), NO_ROBOT);
    // an output array too small: only what fits
    const uint8_t four[4] = {0, 1, 2, 3};
    t.reset(0u, 4, 4);
    batch(p, BATCH_FIRST, four, 1);
    CHECK_EQ(t.add_batch(p, 0u, out, lens, 1), 1);
}

// ---- the robot's side ----------------------------------------------------------------------------
#include "robot.h"

namespace {

uint8_t group_for(uint8_t robot_a, int16_t la, uint8_t robot_b, uint16_t ctr, uint8_t slot0,
                  uint16_t window, uint8_t flags, uint8_t* pkt) {
    uint8_t units[2 * UNIT_SIZE];
    CommandUnit a = unit(robot_a, la, -la, ctr);
    a.flags = flags;
    unit_encode(a, units);
    unit_encode(unit(robot_b, 1, 1, ctr), units + UNIT_SIZE);
    return group_pack(units, 2, slot0, window, pkt);
}

Sensors v2_sample() {
    Sensors s = Sensors();
    s.accel[2] = 16384;
    s.imu_ok = true;
    s.battery = 140;
    s.sample_ms = 0x10203;
    return s;
}

}  // namespace

TEST(v2_robot_applies_its_unit_and_learns_its_slot) {
    Robot r;
    r.init(5, 0, 100, CAPABILITIES_RADIO);
    NullAuth auth;
    uint8_t pkt[GROUP_MAX];
    const uint8_t n = group_for(5, 120, 6, 10, 4, 2000, COMMAND_FLAG_ENABLE, pkt);
    const GroupResult g = r.on_group(pkt, n, 50, 100000u, auth);
    CHECK_EQ(g.kind, RX_COMMAND_APPLIED);
    CHECK(g.mine);
    CHECK(g.has_slot);
    CHECK_EQ(g.slot_us, 100000u + 2000u + 4u * SLOT_US);
    CHECK(r.safety().motors_enabled());
    CHECK_EQ(r.safety().duty_left(), 120);
    CHECK_EQ(r.safety().duty_right(), -120);
    CHECK_EQ(r.safety().last_seq(), 10);
    // robot 6 (second unit) gets slot0 + 1
    Robot r6;
    r6.init(6, 0, 100, CAPABILITIES_RADIO);
    NullAuth auth6;
    const GroupResult g6 = r6.on_group(pkt, n, 50, 100000u, auth6);
    CHECK_EQ(g6.kind, RX_COMMAND_APPLIED);
    CHECK_EQ(g6.slot_us, 100000u + 2000u + 5u * SLOT_US);
    // its UPLINK: TELEMETRY naming the applied ctr, sealed, the gateway's check passes
    uint8_t up[RADIO_MAX_PAYLOAD];
    CHECK_EQ(r.build_uplink(v2_sample(), auth, up, sizeof up), UPLINK_SIZE);
    uint8_t payload[TELEMETRY_V2_PAYLOAD];
    CHECK_EQ(uplink_to_serial(up, UPLINK_SIZE, 5, payload, sizeof payload), STATUS_OK);
    uint8_t tb[TELEMETRY_RADIO_BODY_SIZE];
    tb[0] = MSG_TELEMETRY;
    memcpy(tb + 1, payload + 1, TELEMETRY_FIELDS);
    Telemetry t;
    CHECK_EQ(telemetry_radio_decode(tb, sizeof tb, &t), STATUS_OK);
    CHECK_EQ(t.last_command_seq, 10);  // v2: the command of this very tick (not one exchange old)
    CHECK_EQ(t.timestamp_ms, 0x0203);
    CHECK((t.status & TELEMETRY_STATUS_MOTORS_ENABLED) != 0);
}

TEST(v2_robot_ignores_other_robots_replays_and_bad_packets) {
    Robot r;
    r.init(5, 0, 100, CAPABILITIES_RADIO);
    NullAuth auth;
    uint8_t pkt[GROUP_MAX];
    // a packet for robots 1 and 2 only: not an error, changes nothing
    uint8_t n = group_for(1, 50, 2, 3, 0, 100, COMMAND_FLAG_ENABLE, pkt);
    GroupResult g = r.on_group(pkt, n, 10, 0u, auth);
    CHECK_EQ(g.kind, RX_NOT_MINE);
    CHECK(!g.mine);
    CHECK_EQ(r.counters().bad, 0);
    CHECK(!r.safety().motors_enabled());
    // ours, applied
    n = group_for(5, 50, 2, 3, 0, 100, COMMAND_FLAG_ENABLE, pkt);
    CHECK_EQ(r.on_group(pkt, n, 10, 0u, auth).kind, RX_COMMAND_APPLIED);
    // the very same packet again (a replay, or a gateway resend): refused by the seam, and it
    // refreshes nothing: the failsafe still fires 100 ms after the first
    g = r.on_group(pkt, n, 90, 0u, auth);
    CHECK_EQ(g.kind, RX_BAD);
    CHECK_EQ(r.counters().auth_refused, 1);
    r.update(111);
    CHECK(!r.safety().motors_enabled());
    // a unit with a non-zero tag under the null seam: refused
    n = group_for(5, 60, 2, 4, 0, 100, COMMAND_FLAG_ENABLE, pkt);
    pkt[GROUP_HEADER + 12] = 0x99;
    CHECK_EQ(r.on_group(pkt, n, 120, 0u, auth).kind, RX_BAD);
    CHECK_EQ(r.counters().auth_refused, 2);
    CHECK(!r.safety().motors_enabled());
    // corrupted body lengths / ids: counted bad, nothing applied
    n = group_for(5, 60, 2, 5, 0, 100, COMMAND_FLAG_ENABLE, pkt);
    CHECK_EQ(r.on_group(pkt, static_cast<uint8_t>(n - 1), 130, 0u, auth).kind, RX_BAD);
    CHECK_EQ(r.on_group(pkt, 0, 130, 0u, auth).kind, RX_BAD);
    pkt[0] = MSG_COMMAND;
    CHECK_EQ(r.on_group(pkt, n, 130, 0u, auth).kind, RX_BAD);
    CHECK_EQ(r.counters().bad, 3);
    CHECK(!r.safety().motors_enabled());
    // an ESTOP-flag unit stops and latches
    n = group_for(5, 60, 2, 6, 0, 100, COMMAND_FLAG_ENABLE, pkt);
    CHECK_EQ(r.on_group(pkt, n, 140, 0u, auth).kind, RX_COMMAND_APPLIED);
    CHECK(r.safety().motors_enabled());
    n = group_for(5, 60, 2, 7, NO_SLOT, 100, COMMAND_FLAG_ESTOP, pkt);
    g = r.on_group(pkt, n, 150, 0u, auth);
    CHECK_EQ(g.kind, RX_ESTOP);
    CHECK(!g.has_slot);
    CHECK(!r.safety().motors_enabled());
    CHECK((r.safety().status() & TELEMETRY_STATUS_ESTOP_LATCHED) != 0);
}

// ---- golden vectors: the C++ encodings of protocol/vectors/radio_v2.json's inputs ---------------
// With --dump DIR this writes DIR/radio_v2_cpp.txt ("name hex" per line);
// tests/firmware/test_radio_v2_vectors.py compares it with the Python codec's radio_v2.json.
#include <stdio.h>

namespace {

void hex_line(FILE* fp, const char* name, const uint8_t* b, uint8_t n) {
    fprintf(fp, "%s ", name);
    for (uint8_t i = 0; i < n; ++i) fprintf(fp, "%02x", b[i]);
    fprintf(fp, "\n");
}

}  // namespace

TEST(v2_vectors_dump) {
    uint8_t unit3[UNIT_SIZE];
    CommandUnit u3 = unit(3, 100, -100, 42);
    const uint8_t tag[4] = {0x11, 0x22, 0x33, 0x44};
    memcpy(u3.tag, tag, 4);
    unit_encode(u3, unit3);
    uint8_t estop[UNIT_SIZE];
    CommandUnit e = unit(2, 0, 0, 0xFFFF);
    e.flags = COMMAND_FLAG_ESTOP;
    e.expiry_ms = 1000;
    unit_encode(e, estop);
    uint8_t units[2 * UNIT_SIZE];
    unit_encode(unit(4, 40, -40, 7), units);
    unit_encode(unit(9, 90, -90, 7), units + UNIT_SIZE);
    uint8_t g2[GROUP_MAX];
    uint8_t g1[GROUP_MAX];
    const uint8_t n2 = group_pack(units, 2, 6, 1234, g2);
    const uint8_t n1 = group_pack(units, 1, NO_SLOT, 0, g1);
    // the uplink: the robot's own packing, NullAuth's first counter value (1)
    Telemetry t;
    memset(&t, 0, sizeof t);
    t.seq = 9;
    t.last_command_seq = 77;
    t.encoder_left = -5;
    uint8_t tb[TELEMETRY_RADIO_BODY_SIZE];
    size_t w = 0;
    CHECK_EQ(telemetry_radio_encode(t, tb, sizeof tb, &w), STATUS_OK);
    NullAuth auth;
    uint8_t up[RADIO_MAX_PAYLOAD];
    // auth_failures 3: the golden vector uplink/robot6 (protocol/radio_v2.py)
    const uint8_t nu = uplink_pack(6, tb, static_cast<uint8_t>(w), 3u, auth, up, sizeof up);
    CHECK_EQ(nu, UPLINK_SIZE);
    uint8_t tv2[TELEMETRY_V2_PAYLOAD];
    CHECK_EQ(uplink_to_serial(up, nu, 6, tv2, sizeof tv2), STATUS_OK);
    CHECK_EQ(n2, GROUP_MAX);
    CHECK_EQ(n1, GROUP_HEADER + UNIT_SIZE);
    if (fwtest::g_dump_dir == nullptr) return;
    char path[512];
    snprintf(path, sizeof path, "%s/radio_v2_cpp.txt", fwtest::g_dump_dir);
    FILE* fp = fopen(path, "w");
    CHECK(fp != nullptr);
    if (fp == nullptr) return;
    hex_line(fp, "unit/robot3", unit3, UNIT_SIZE);
    hex_line(fp, "unit/robot2_estop", estop, UNIT_SIZE);
    hex_line(fp, "group/two-units", g2, n2);
    hex_line(fp, "group/one-unit-no-slot", g1, n1);
    hex_line(fp, "uplink/robot6", up, nu);
    hex_line(fp, "telemetry_v2/robot6", tv2, TELEMETRY_V2_PAYLOAD);
    fclose(fp);
}
