// test_traffic.cpp: full 100 Hz traffic for 12 robots through the gateway logic.
//
// The host writes one COMMAND per robot per tick, as one burst at the line rate (1 Mbaud,
// 10-bit frames), plus a HELLO every second; bytes land in a 255-byte ring like the firmware's
// 256-byte UART receive ring; reading and writing cost the CPU time measured on the AVR (sim.h).
// In the worst-case runs every radio transaction blocks the gateway for the modelled worst case
// (no draining while it waits).  Nothing may be lost, no robot may be starved, no command may
// outlive its expiry, and the newest command always gets through.  Where the CPU cannot serve
// every robot every tick (12 robots at 100 Hz), the rotation shares the ticks fairly.
#include <stdio.h>

#include "check.h"
#include "sim.h"

using namespace fwsim;

static const uint64_t MS = 1000000u;  // ns
static const int TICKS = 200;           // 2 s of traffic
static const uint8_t N = 12;
static const uint16_t EXPIRY = 100;

struct Run {
    uint32_t overruns;
    uint32_t ring_max;
    uint32_t frames_in;
    uint32_t deferred;
    uint32_t min_commands;
    uint32_t max_commands;
    uint32_t min_telemetry;
    uint32_t link_stats;
    uint32_t ticks;
    uint32_t decoder_errors;
    uint32_t expiry_violations;
    uint32_t bytes_out;
    uint64_t max_transaction_us;
    uint32_t retries;
    uint32_t worst_us;
};

static World* g_world = nullptr;
static uint64_t g_phase_ns = 0;
static uint32_t g_expiry_violations = 0;
static uint64_t g_period_ns = 10u * MS;

static void check_expiry(void*, uint8_t /*robot*/, const uint8_t* body, uint8_t len) {
    if (len == 0 || body[0] != MSG_COMMAND) return;
    Command c;
    if (command_radio_decode(body, len, &c) != STATUS_OK) {
        ++g_expiry_violations;
        return;
    }
    // seq k was written at phase + (k - 1) periods; the gateway times a command from when it
    // decodes it: at most the burst's line time (<= 2 ms) plus one blocking transaction plus the
    // frames drained before it after that (<= 3 ms) later; millis() adds up to 1 ms.
    const uint64_t host_sent = g_phase_ns + static_cast<uint64_t>(c.seq - 1u) * g_period_ns;
    const uint64_t allowed_end = host_sent + (EXPIRY + 2u + 3u + 1u) * MS;
    const uint64_t robot_end = g_world->clock.now_ns + static_cast<uint64_t>(c.expiry_ms) * MS;
    if (robot_end > allowed_end) ++g_expiry_violations;
}

static Run run_traffic(uint8_t n, RadioMode mode, uint64_t phase_ns, uint8_t retries,
                       const char* dump_name, uint16_t tick_us = 10000) {
    World& w = fresh_world();
    g_world = &w;
    g_phase_ns = phase_ns;
    g_period_ns = static_cast<uint64_t>(tick_us) * 1000u;
    g_expiry_violations = 0;
    w.radio.mode = mode;
    w.radio.call_idle = mode == RADIO_MODELLED;
    w.radio.on_body = &check_expiry;
    for (uint8_t i = 0; i < n; ++i) w.radio.add_robot(i);
    w.begin();
    const uint32_t mask = n >= 32 ? 0xFFFFFFFFu : ((1u << n) - 1u);
    uint8_t f[MAX_ENCODED_FRAME];
    size_t len = encode_config(mask, tick_us, retries, 1, f);
    w.send_at(0, f, len);
    uint32_t frames = 1;
    // start the traffic at phase_ns (the config is applied well before)
    for (int k = 0; k < TICKS; ++k) {
        const uint64_t t = phase_ns + static_cast<uint64_t>(k) * g_period_ns;
        for (uint8_t i = 0; i < n; ++i) {
            len = encode_command(i, static_cast<uint16_t>(k + 1), static_cast<int16_t>(k % 200),
                                 static_cast<int16_t>(-(k % 200)), COMMAND_FLAG_ENABLE, EXPIRY, f);
            w.send_at(t, f, len);
            ++frames;
        }
        if (k % 100 == 50) {
            Hello h;
            h.protocol_version = PROTOCOL_VERSION;
            h.schema_hash = SCHEMA_HASH;
            hello_frame_encode(h, f, sizeof f, &len);
            w.send_at(t, f, len);
            ++frames;
        }
    }
    // then 12 more periods (the last commands are held for their 100 ms expiry)
    w.step_until(phase_ns + static_cast<uint64_t>(TICKS) * g_period_ns + 12u * g_period_ns);
    Run r;
    r.overruns = w.serial.overruns_total;
    r.ring_max = w.serial.ring_max;
    r.frames_in = frames;
    r.deferred = w.gateway.counters().deferred;
    r.min_commands = 0xFFFFFFFFu;
    r.max_commands = 0u;
    r.min_telemetry = 0xFFFFFFFFu;
    for (uint8_t i = 0; i < n; ++i) {
        if (w.radio.robots[i].commands < r.min_commands) r.min_commands = w.radio.robots[i].commands;
        if (w.radio.robots[i].commands > r.max_commands) r.max_commands = w.radio.robots[i].commands;
        if (w.host.telemetry_per_robot[i] < r.min_telemetry) r.min_telemetry = w.host.telemetry_per_robot[i];
        CHECK_EQ(w.radio.robots[i].robot.safety().last_seq(), TICKS);  // the newest got through
    }
    r.link_stats = w.host.by_id[MSG_LINK_STATS];
    r.ticks = w.gateway.counters().ticks;
    // one LINK_STATS per tick with a team (the ticks before the CONFIG have none)
    CHECK(r.link_stats <= r.ticks && r.link_stats + 1u >= r.ticks);
    const DecoderCounters& d = w.gateway.decoder_counters();
    r.decoder_errors = d.cobs + d.oversize + d.crc + d.truncated + d.version + d.unknown_id + d.bad_length;
    CHECK_EQ(d.frames, frames);  // every frame the host wrote was decoded
    CHECK(w.serial.all_delivered());
    CHECK_EQ(w.host.bad, 0);
    r.expiry_violations = g_expiry_violations;
    r.bytes_out = static_cast<uint32_t>(w.serial.n_out);
    r.max_transaction_us = w.radio.max_transaction_ns / 1000u;
    r.retries = w.gateway.effective_retries();
    r.worst_us = w.gateway.worst_transaction_us();
    if (dump_name != nullptr && fwtest::g_dump_dir != nullptr) {
        char path[512];
        snprintf(path, sizeof path, "%s/%s.bin", fwtest::g_dump_dir, dump_name);
        FILE* fp = fopen(path, "wb");
        CHECK(fp != nullptr);
        if (fp != nullptr) {
            CHECK_EQ(fwrite(w.serial.out, 1, w.serial.n_out, fp), w.serial.n_out);
            fclose(fp);
        }
        snprintf(path, sizeof path, "%s/%s.txt", fwtest::g_dump_dir, dump_name);
        fp = fopen(path, "w");
        CHECK(fp != nullptr);
        if (fp != nullptr) {
            fprintf(fp, "telemetry %u\nlink_stats %u\nready %u\nerror %u\n",
                    w.host.by_id[MSG_TELEMETRY], w.host.by_id[MSG_LINK_STATS],
                    w.host.by_id[MSG_READY], w.host.by_id[MSG_ERROR]);
            fclose(fp);
        }
    }
    return r;
}

static void report(const Run& r) {
    METRIC("overruns", r.overruns);
    METRIC("ring_max_bytes", r.ring_max);
    METRIC("frames_in", r.frames_in);
    METRIC("deferred", r.deferred);
    METRIC("min_commands_per_robot", r.min_commands);
    METRIC("max_commands_per_robot", r.max_commands);
    METRIC("service_ratio", r.min_commands / static_cast<double>(TICKS));
    METRIC("min_telemetry_per_robot", r.min_telemetry);
    METRIC("link_stats", r.link_stats);
    METRIC("ticks", r.ticks);
    METRIC("bytes_out_per_tick", r.bytes_out / static_cast<double>(TICKS));
    METRIC("max_transaction_us", r.max_transaction_us);
    METRIC("effective_retries", r.retries);
    METRIC("expiry_violations", r.expiry_violations);
}

// Every robot, every tick: the CPU time fits (4 robots at 100 Hz, 12 robots at an 18 ms tick).
static void every_tick(uint8_t n, uint16_t tick_us, const char* dump) {
    const Run r = run_traffic(n, RADIO_MODELLED, 3 * MS, 2, dump, tick_us);
    report(r);
    CHECK_EQ(r.overruns, 0);
    CHECK_EQ(r.decoder_errors, 0);
    CHECK_EQ(r.expiry_violations, 0);
    CHECK(r.min_commands >= TICKS - 1);
    CHECK(r.min_telemetry >= TICKS - 2);  // one exchange old; the first ACK is READY
    CHECK(r.ticks >= TICKS);
    CHECK_EQ(r.deferred, 0);
}

TEST(traffic_4_robots_100hz_every_tick) { every_tick(4, 10000, "gateway_out_4"); }
TEST(traffic_12_robots_18ms_tick_every_tick) { every_tick(12, 18000, nullptr); }

// 12 robots at 100 Hz: more CPU work than a 10 ms tick holds.  Nothing is lost, the newest
// command always gets through, and the rotation shares the radio fairly.
TEST(traffic_12_robots_100hz_modelled_radio) {
    const Run r = run_traffic(N, RADIO_MODELLED, 3 * MS, 2, "gateway_out_12");
    report(r);
    CHECK_EQ(r.overruns, 0);
    CHECK_EQ(r.decoder_errors, 0);
    CHECK_EQ(r.expiry_violations, 0);
    CHECK(r.min_commands >= TICKS / 2);
    CHECK(r.max_commands - r.min_commands <= TICKS / 10);
}

static void worst_case(uint64_t phase_ns) {
    const Run r = run_traffic(N, RADIO_BLOCK_WORST, phase_ns, 2, nullptr);
    report(r);
    CHECK_EQ(r.overruns, 0);
    CHECK(r.ring_max < 255);
    CHECK_EQ(r.decoder_errors, 0);
    CHECK_EQ(r.expiry_violations, 0);
    CHECK_EQ(r.max_transaction_us, r.worst_us);  // the radio did block for the worst case
    CHECK(r.deferred > 0);  // 12 blocking transactions do not fit a tick
    CHECK(r.min_commands >= TICKS / 5);  // ~30 %: the blocking radio leaves ~3.5 per tick
    CHECK(r.max_commands - r.min_commands <= TICKS / 20);
}

TEST(traffic_12_robots_radio_blocks_worst_case_phase0) { worst_case(0); }
TEST(traffic_12_robots_radio_blocks_worst_case_phase3) { worst_case(3 * MS); }
TEST(traffic_12_robots_radio_blocks_worst_case_phase7) { worst_case(7 * MS + 300000u); }

TEST(traffic_3_robots_radio_blocks_worst_case_with_retries) {
    const Run r = run_traffic(3, RADIO_BLOCK_WORST, 5 * MS, 15, nullptr);
    report(r);
    CHECK(r.retries >= 1);  // room for retries with 3 robots
    CHECK_EQ(r.overruns, 0);
    CHECK_EQ(r.decoder_errors, 0);
    CHECK_EQ(r.expiry_violations, 0);
    CHECK_EQ(r.deferred, 0);
    CHECK(r.min_commands >= (TICKS * 8) / 10);  // some ticks start late (CPU + blocking radio)
}
