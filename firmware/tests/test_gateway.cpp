// test_gateway.cpp: the gateway's serial protocol and radio schedule (logic/gateway.*), run in
// the simulated world of sim.h against the real robot logic.
#include "check.h"
#include "sim.h"

using namespace fwsim;

static const uint64_t MS = 1000000u;  // ns

static void send_frame_at(World& w, uint64_t t, const uint8_t* f, size_t n) { w.send_at(t, f, n); }

static void configure(World& w, uint64_t t, uint32_t mask, uint16_t tick_us = 10000,
                      uint8_t retries = 2, uint8_t ard = 1) {
    uint8_t f[MAX_ENCODED_FRAME];
    const size_t n = encode_config(mask, tick_us, retries, ard, f);
    send_frame_at(w, t, f, n);
}

static void command_at(World& w, uint64_t t, uint8_t robot, uint16_t seq, int16_t duty,
                       uint8_t flags = COMMAND_FLAG_ENABLE, uint16_t expiry = 100) {
    uint8_t f[MAX_ENCODED_FRAME];
    const size_t n = encode_command(robot, seq, duty, duty, flags, expiry, f);
    send_frame_at(w, t, f, n);
}

static const Error* find_error(const HostView& h, uint8_t ref_id, uint8_t code) {
    for (uint32_t i = 0; i < h.n_errors && i < 64u; ++i) {
        if (h.errors[i].ref_id == ref_id && h.errors[i].code == code) return &h.errors[i];
    }
    return nullptr;
}

TEST(gateway_ready_at_boot_and_on_hello) {
    World& w = fresh_world();
    w.begin();
    w.step_until(1 * MS);
    CHECK_EQ(w.host.by_id[MSG_READY], 1);
    CHECK_EQ(w.host.last_ready.role, ROLE_GATEWAY);
    CHECK_EQ(w.host.last_ready.schema_hash, SCHEMA_HASH);
    CHECK_EQ(w.host.last_ready.max_robots, GATEWAY_MAX_ROBOTS);
    CHECK((w.host.last_ready.capabilities & CAPABILITIES_RADIO) != 0);
    Hello h;
    h.protocol_version = PROTOCOL_VERSION;
    h.schema_hash = SCHEMA_HASH;
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    CHECK_EQ(hello_frame_encode(h, f, sizeof f, &n), STATUS_OK);
    w.send_at(2 * MS, f, n);
    w.step_until(4 * MS);
    CHECK_EQ(w.host.by_id[MSG_READY], 2);
    // a frame of another protocol version is answered with READY too (its frozen prefix)
    uint8_t payload[HELLO_PAYLOAD_SIZE] = {9, 0, 0, 0, 0};
    CHECK_EQ(frame_encode_raw(9, MSG_HELLO, payload, sizeof payload, f, sizeof f, &n), STATUS_OK);
    w.send_at(5 * MS, f, n);
    w.step_until(7 * MS);
    CHECK_EQ(w.host.by_id[MSG_READY], 3);
    CHECK_EQ(w.gateway.decoder_counters().version, 1);
    CHECK(find_error(w.host, MSG_HELLO, ERROR_CODE_SCHEMA_MISMATCH) == nullptr);
    // same version, another schema hash: READY and ERROR(schema_mismatch)
    h.schema_hash = SCHEMA_HASH ^ 0x00010000u;
    CHECK_EQ(hello_frame_encode(h, f, sizeof f, &n), STATUS_OK);
    w.send_at(8 * MS, f, n);
    w.step_until(10 * MS);
    CHECK_EQ(w.host.by_id[MSG_READY], 4);
    const Error* e = find_error(w.host, MSG_HELLO, ERROR_CODE_SCHEMA_MISMATCH);
    CHECK(e != nullptr);
    if (e != nullptr) CHECK_EQ(e->detail, static_cast<uint16_t>(SCHEMA_HASH & 0xFFFFu));  // ours
}

TEST(gateway_ready_carries_the_hardware_layers_extra_capabilities) {
    World& w = fresh_world();
    w.gateway.set_extra_capabilities(CAPABILITIES_EMULATED);
    w.begin();
    w.step_until(1 * MS);
    CHECK_EQ(w.host.last_ready.capabilities, CAPABILITIES_RADIO | CAPABILITIES_EMULATED);
    World& plain = fresh_world();  // a fresh gateway (w is gone): none
    plain.begin();
    plain.step_until(1 * MS);
    CHECK_EQ(plain.host.last_ready.capabilities, CAPABILITIES_RADIO);
}

TEST(gateway_config_and_robot_address_answer_ok) {
    World& w = fresh_world();
    w.begin();
    configure(w, 1 * MS, 0x0000000Eu, 20000, 15, 0);  // robots 1, 2, 3
    RobotAddress a;
    a.robot = 2;
    const uint8_t addr[5] = {1, 2, 3, 4, 5};
    memcpy(a.address, addr, 5);
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    CHECK_EQ(robot_address_frame_encode(a, f, sizeof f, &n), STATUS_OK);
    w.send_at(1 * MS, f, n);  // right behind the CONFIG: must see the new team
    a.robot = 9;
    CHECK_EQ(robot_address_frame_encode(a, f, sizeof f, &n), STATUS_OK);
    w.send_at(1 * MS, f, n);
    w.step_until(5 * MS);
    CHECK_EQ(w.gateway.team_size(), 3);
    CHECK_EQ(w.gateway.tick_us(), 20000);
    const Error* ok = find_error(w.host, MSG_CONFIG, ERROR_CODE_OK);
    CHECK(ok != nullptr);
    // ARD raised to 500 us for 24-byte ACK payloads; ARC clamped so 3 robots fit 19.5 ms
    CHECK_EQ(w.gateway.effective_retry_delay(), 1);
    CHECK(w.gateway.effective_retries() < 15);
    CHECK(3u * w.gateway.worst_transaction_us() <=
          20000u - GATEWAY_TICK_RESERVE_US - 3u * GATEWAY_CPU_PER_ROBOT_US);
    if (ok != nullptr) {
        CHECK_EQ(ok->detail & 0xFF, w.gateway.effective_retries());
        CHECK_EQ(ok->detail >> 8, 1);
    }
    CHECK_EQ(w.radio.settings.retries, w.gateway.effective_retries());
    CHECK(find_error(w.host, MSG_ROBOT_ADDRESS, ERROR_CODE_OK) != nullptr);
    const Error* unknown = find_error(w.host, MSG_ROBOT_ADDRESS, ERROR_CODE_UNKNOWN_ROBOT);
    CHECK(unknown != nullptr);
    if (unknown != nullptr) CHECK_EQ(unknown->detail, 9);
    const Slot* s2 = w.gateway.slot_for_robot(2);
    CHECK(s2 != nullptr);
    if (s2 != nullptr) CHECK(memcmp(s2->address, addr, 5) == 0);
    const Slot* s3 = w.gateway.slot_for_robot(3);
    CHECK(s3 != nullptr);
    if (s3 != nullptr) {
        CHECK_EQ(s3->address[0], DAFTC_ADDRESS_BASE0);
        CHECK_EQ(s3->address[4], 3);
    }
    // a later CONFIG keeps the override and the counters of robots that stay
    configure(w, 6 * MS, 0x00000014u);  // robots 2, 4
    w.step_until(10 * MS);
    CHECK_EQ(w.gateway.team_size(), 2);
    s2 = w.gateway.slot_for_robot(2);
    CHECK(s2 != nullptr);
    if (s2 != nullptr) CHECK(memcmp(s2->address, addr, 5) == 0);
    CHECK(w.gateway.slot_for_robot(3) == nullptr);
    CHECK(w.gateway.slot_for_robot(4) != nullptr);
}

TEST(gateway_refuses_bad_config_and_unknown_robots) {
    World& w = fresh_world();
    w.begin();
    command_at(w, 1 * MS, 3, 1, 10);  // before any CONFIG
    configure(w, 2 * MS, 0x00FFFFFFu);  // 24 robots > GATEWAY_MAX_ROBOTS
    w.step_until(5 * MS);
    CHECK(find_error(w.host, MSG_COMMAND, ERROR_CODE_NOT_CONFIGURED) != nullptr);
    const Error* e = find_error(w.host, MSG_CONFIG, ERROR_CODE_OUT_OF_RANGE);
    CHECK(e != nullptr);
    if (e != nullptr) CHECK_EQ(e->detail, 24);
    CHECK_EQ(w.gateway.team_size(), 0);
    configure(w, 6 * MS, 0x2u);
    command_at(w, 7 * MS, 5, 1, 10);
    // a range error: duty 300
    uint8_t payload[COMMAND_PAYLOAD_SIZE] = {1, 1, 0, 0x2C, 0x01, 0, 0, 1, 100, 0};
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    CHECK_EQ(frame_encode(MSG_COMMAND, payload, sizeof payload, f, sizeof f, &n), STATUS_OK);
    w.send_at(8 * MS, f, n);
    w.step_until(12 * MS);
    const Error* u = find_error(w.host, MSG_COMMAND, ERROR_CODE_UNKNOWN_ROBOT);
    CHECK(u != nullptr);
    if (u != nullptr) CHECK_EQ(u->detail, 5);
    CHECK(find_error(w.host, MSG_COMMAND, ERROR_CODE_OUT_OF_RANGE) != nullptr);
    CHECK_EQ(w.gateway.counters().range_errors, 1);
}

TEST(gateway_relays_command_and_telemetry) {
    World& w = fresh_world();
    w.radio.add_robot(4);
    w.begin();
    configure(w, 0, 1u << 4);
    for (int k = 0; k < 20; ++k) command_at(w, (5 + 10 * k) * MS, 4, static_cast<uint16_t>(k + 1), 120);
    w.step_until(215 * MS);
    const SimRobot& r = w.radio.robots[4];
    CHECK_EQ(r.robot.safety().last_seq(), 20);
    CHECK(r.robot.safety().motors_enabled());
    CHECK_EQ(r.robot.safety().duty_left(), 120);
    CHECK(w.host.telemetry_per_robot[4] >= 15);  // one per exchange after the READY
    CHECK_EQ(w.host.last_telemetry[4].robot, 4);
    CHECK_EQ(w.host.last_telemetry[4].accel_z, 16384);
    CHECK(w.host.last_telemetry[4].last_command_seq >= 19);
    CHECK((w.host.last_telemetry[4].status & TELEMETRY_STATUS_MOTORS_ENABLED) != 0);
    CHECK(w.host.link_stats_per_robot[4] >= 19);  // one LINK_STATS per tick
    CHECK(w.gateway.slot_for_robot(4)->acked > 15);
    CHECK_EQ(w.host.bad, 0);
    CHECK_EQ(w.gateway.counters().ack_errors, 0);
}

TEST(gateway_never_sends_a_command_past_its_expiry) {
    World& w = fresh_world();
    w.radio.add_robot(1);
    w.begin();
    configure(w, 0, 1u << 1);
    command_at(w, 3 * MS, 1, 1, 50, COMMAND_FLAG_ENABLE, 35);
    w.step_until(25 * MS);
    const uint32_t sent_25 = w.radio.robots[1].commands;
    CHECK(sent_25 >= 2);  // resent every tick
    // the relayed expiry is what remains
    CHECK(w.radio.robots[1].last_expiry_rx < 35);
    w.step_until(100 * MS);
    const uint32_t sent_100 = w.radio.robots[1].commands;
    CHECK(sent_100 <= 4);  // 35 ms at 10 ms ticks
    const uint64_t last = w.radio.robots[1].last_rx_ns;
    CHECK(last < 3 * MS + 35 * MS);
    CHECK_EQ(w.gateway.counters().expired, 1);
    // the robot stopped at the expiry and latched the failsafe 100 ms after the command
    w.step_until(150 * MS);
    CHECK(!w.radio.robots[1].robot.safety().motors_enabled());
    CHECK((w.radio.robots[1].robot.safety().status() & TELEMETRY_STATUS_FAILSAFE) != 0);
}

TEST(gateway_estop_reaches_every_robot_at_once) {
    World& w = fresh_world();
    for (uint8_t i = 0; i < 6; ++i) w.radio.add_robot(i);
    w.begin();
    configure(w, 0, 0x3Fu);
    for (int k = 0; k < 5; ++k) {
        for (uint8_t i = 0; i < 6; ++i) command_at(w, (2 + 10 * k) * MS, i, static_cast<uint16_t>(k + 1), 80);
    }
    w.step_until(47 * MS);
    for (uint8_t i = 0; i < 6; ++i) CHECK(w.radio.robots[i].robot.safety().motors_enabled());
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    Estop e;
    e.reason = 0;
    CHECK_EQ(estop_frame_encode(e, f, sizeof f, &n), STATUS_OK);
    w.send_at(48 * MS, f, n);
    w.step_until(48 * MS + 6 * MS);  // well before the next regular tick at 50 ms + processing
    for (uint8_t i = 0; i < 6; ++i) {
        CHECK_EQ(w.radio.robots[i].estops, 1);
        CHECK(!w.radio.robots[i].robot.safety().motors_enabled());
        CHECK((w.radio.robots[i].robot.safety().status() & TELEMETRY_STATUS_ESTOP_LATCHED) != 0);
    }
    // held commands were dropped: nothing more is sent without new commands
    const uint32_t before = w.radio.robots[0].commands;
    w.step_until(90 * MS);
    CHECK_EQ(w.radio.robots[0].commands, before);
    CHECK_EQ(w.radio.robots[0].estops, 1);  // ACKed once: not resent
    // a newer enabled command resumes
    command_at(w, 91 * MS, 0, 10, 60);
    w.step_until(110 * MS);
    CHECK(w.radio.robots[0].robot.safety().motors_enabled());
}

TEST(gateway_estop_is_resent_until_acked) {
    World& w = fresh_world();
    w.radio.add_robot(0);
    w.radio.add_robot(1);
    w.begin();
    configure(w, 0, 0x3u);
    command_at(w, 2 * MS, 0, 1, 80);
    command_at(w, 2 * MS, 1, 1, 80);
    w.step_until(15 * MS);
    w.radio.robots[1].alive = false;  // robot 1 out of range
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    Estop e;
    e.reason = 1;
    CHECK_EQ(estop_frame_encode(e, f, sizeof f, &n), STATUS_OK);
    w.send_at(16 * MS, f, n);
    w.step_until(60 * MS);
    CHECK_EQ(w.radio.robots[0].estops, 1);
    const Slot* s1 = w.gateway.slot_for_robot(1);
    CHECK(s1 != nullptr);
    if (s1 != nullptr) {
        CHECK((s1->state & SLOT_ESTOP_PENDING) != 0);
        CHECK(s1->lost >= 4);
    }
    w.radio.robots[1].alive = true;  // back in range: gets the ESTOP first, then the command
    const uint32_t commands_before = w.radio.robots[1].commands;
    command_at(w, 61 * MS, 1, 2, 80);
    w.step_until(75 * MS);
    CHECK_EQ(w.radio.robots[1].estops, 1);
    CHECK(w.radio.robots[1].commands > commands_before);
    CHECK_EQ(w.radio.robots[1].robot.safety().last_seq(), 2);
    CHECK(w.radio.robots[1].robot.safety().motors_enabled());  // the newer enabled command
    if (s1 != nullptr) CHECK((w.gateway.slot_for_robot(1)->state & SLOT_ESTOP_PENDING) == 0);
}

TEST(gateway_tick_too_short_still_serves_everyone_in_turn) {
    World& w = fresh_world();
    w.radio.add_robot(0);
    w.radio.add_robot(1);
    w.radio.add_robot(2);
    w.begin();
    configure(w, 0, 0x7u, 1000, 5, 1);  // 1 ms: not even one transaction fits the budget
    for (int k = 0; k < 20; ++k) {
        for (uint8_t i = 0; i < 3; ++i) command_at(w, (2 + 10 * k) * MS, i, static_cast<uint16_t>(k + 1), 50);
    }
    w.step_until(210 * MS);
    CHECK_EQ(w.gateway.effective_retries(), 0);
    uint32_t total = 0;
    for (uint8_t i = 0; i < 3; ++i) {
        CHECK(w.radio.robots[i].commands >= 20);  // the first transaction of a tick always runs
        CHECK_EQ(w.radio.robots[i].robot.safety().last_seq(), 20);
        total += w.radio.robots[i].commands;
    }
    CHECK(w.gateway.counters().deferred > 0);
    METRIC("transactions", total);
}

TEST(gateway_dead_robot_does_not_stall_the_others) {
    World& w = fresh_world();
    for (uint8_t i = 0; i < 6; ++i) w.radio.add_robot(i);
    w.radio.robots[3].alive = false;
    w.begin();
    configure(w, 0, 0x3Fu, 10000, 15, 1);  // asks for 15 retries: clamped
    const int ticks = 100;
    for (int k = 0; k < ticks; ++k) {
        for (uint8_t i = 0; i < 6; ++i) command_at(w, (5 + 10 * k) * MS, i, static_cast<uint16_t>(k + 1), 90);
    }
    w.step_until((10 * ticks + 10) * MS);
    CHECK_EQ(w.gateway.effective_retries(), 0);  // 6 robots leave no room for retries
    for (uint8_t i = 0; i < 6; ++i) {
        if (i == 3) continue;
        CHECK_EQ(w.radio.robots[i].robot.safety().last_seq(), ticks);
        CHECK(w.radio.robots[i].commands >= static_cast<uint32_t>(ticks) - 1u);
    }
    const Slot* s3 = w.gateway.slot_for_robot(3);
    CHECK(s3 != nullptr);
    if (s3 != nullptr) {
        CHECK_EQ(s3->acked, 0);
        CHECK(s3->lost >= static_cast<uint32_t>(ticks) - 1u);
        CHECK_EQ(w.host.last_link_stats[3].acked, 0);
        CHECK(w.host.last_link_stats[3].lost > 0);
    }
    CHECK_EQ(w.gateway.counters().deferred, 0);
    METRIC("effective_retries", w.gateway.effective_retries());
}

TEST(gateway_counts_garbage_and_keeps_working) {
    World& w = fresh_world();
    w.radio.add_robot(2);
    w.begin();
    configure(w, 0, 1u << 2);
    uint64_t rng = 0x9E3779B97F4A7C15ull;
    uint8_t junk[200];
    for (int k = 0; k < 50; ++k) {
        for (size_t i = 0; i < sizeof junk; ++i) {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            junk[i] = static_cast<uint8_t>(rng);
        }
        const size_t len = 20u + static_cast<size_t>(rng % 150u);
        w.send_at((3 + 20 * k) * MS, junk, len);
        const uint8_t zero = 0;
        w.send_at((3 + 20 * k) * MS, &zero, 1);  // resync point
        command_at(w, (3 + 20 * k) * MS, 2, static_cast<uint16_t>(k + 1), 70);
    }
    // a corrupted but otherwise valid COMMAND (bad CRC) and an oversize run
    uint8_t f[MAX_ENCODED_FRAME];
    const size_t n = encode_command(2, 999, 1, 1, COMMAND_FLAG_ENABLE, 100, f);
    f[3] ^= 0x01;
    w.send_at(1005 * MS, f, n);
    uint8_t big[150];
    memset(big, 0x11, sizeof big);
    w.send_at(1006 * MS, big, sizeof big);
    const uint8_t zero = 0;
    w.send_at(1006 * MS, &zero, 1);
    command_at(w, 1007 * MS, 2, 51, 70);
    w.step_until(1100 * MS);
    CHECK_EQ(w.radio.robots[2].robot.safety().last_seq(), 51);
    CHECK(w.radio.robots[2].robot.safety().last_seq() != 999);
    const DecoderCounters& d = w.gateway.decoder_counters();
    CHECK(d.crc >= 1);
    CHECK(d.oversize >= 1);
    const uint32_t errors = d.cobs + d.oversize + d.crc + d.truncated + d.version + d.unknown_id +
                            d.bad_length;
    CHECK(errors >= 50);
    CHECK(d.frames >= 52);
    // LINK_STATS carries the counters
    const LinkStats& ls = w.host.last_link_stats[2];
    CHECK_EQ(ls.serial_crc_errors, d.crc);
    CHECK_EQ(ls.serial_unknown, d.unknown_id + d.version + w.gateway.counters().wrong_direction);
    CHECK_EQ(ls.serial_overruns, 0);
    METRIC("garbage_errors_counted", errors);
}

TEST(gateway_robot_ready_mismatch_is_reported) {
    World& w = fresh_world();
    w.radio.add_robot(6);
    Ready r;
    r.protocol_version = PROTOCOL_VERSION;
    r.schema_hash = SCHEMA_HASH ^ 1u;
    r.build_id = 0;
    r.role = ROLE_ROBOT;
    r.capabilities = 0;
    r.max_robots = 0;
    size_t n = 0;
    CHECK_EQ(ready_radio_encode(r, w.radio.robots[6].ack, 32, &n), STATUS_OK);
    w.radio.robots[6].ack_len = static_cast<uint8_t>(n);
    w.begin();
    configure(w, 0, 1u << 6);
    command_at(w, 2 * MS, 6, 1, 10);
    w.step_until(30 * MS);
    const Error* e = find_error(w.host, MSG_READY, ERROR_CODE_SCHEMA_MISMATCH);
    CHECK(e != nullptr);
    if (e != nullptr) CHECK_EQ(e->detail, 6);
    const Slot* s = w.gateway.slot_for_robot(6);
    CHECK(s != nullptr && (s->state & SLOT_READY_SEEN) != 0);
}

TEST(gateway_robot_ready_of_another_version_and_length_is_reported) {
    World& w = fresh_world();
    w.radio.add_robot(5);
    // version 2's READY, 4 bytes longer: only its 6-byte prefix (id, version, hash) is frozen
    uint8_t* a = w.radio.robots[5].ack;
    const uint8_t body[18] = {MSG_READY, PROTOCOL_VERSION + 1, 0x11, 0x22, 0x33, 0x44};
    for (uint8_t i = 0; i < sizeof body; ++i) a[i] = body[i];
    w.radio.robots[5].ack_len = sizeof body;
    w.begin();
    configure(w, 0, 1u << 5);
    command_at(w, 2 * MS, 5, 1, 10);
    w.step_until(30 * MS);
    const Error* e = find_error(w.host, MSG_READY, ERROR_CODE_VERSION_MISMATCH);
    CHECK(e != nullptr);
    if (e != nullptr) CHECK_EQ(e->detail, 5);
    const Slot* s = w.gateway.slot_for_robot(5);
    CHECK(s != nullptr && (s->state & SLOT_READY_SEEN) != 0);
    CHECK_EQ(w.gateway.counters().ack_errors, 0);
}

TEST(gateway_command_held_behind_an_estop_still_expires) {
    World& w = fresh_world();
    w.radio.add_robot(0);
    w.begin();
    configure(w, 0, 0x1u);
    w.step_until(3 * MS);
    w.radio.robots[0].alive = false;
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    Estop e;
    e.reason = 0;
    CHECK_EQ(estop_frame_encode(e, f, sizeof f, &n), STATUS_OK);
    w.send_at(4 * MS, f, n);
    command_at(w, 6 * MS, 0, 7, 90, COMMAND_FLAG_ENABLE, 30);  // held behind the ESTOP
    w.step_until(100 * MS);
    w.radio.robots[0].alive = true;
    w.step_until(150 * MS);
    CHECK_EQ(w.radio.robots[0].estops, 1);
    CHECK_EQ(w.radio.robots[0].commands, 0);  // expired while the robot was away: never sent
    CHECK_EQ(w.gateway.counters().expired, 1);
    CHECK(!w.radio.robots[0].robot.safety().motors_enabled());
}
