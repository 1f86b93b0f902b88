// fuzz_gateway_v2_radio.cpp: libFuzzer target for the gateway's radio schedule v2 relay path
// (issue 15): the packets heard in the UPLINK window are the fuzzer's (anyone on the channel can
// send in a robot's slot), while the host keeps four robots commanded with COMMAND_BATCH every
// 10 ms.  The gateway holds no key: it checks each UPLINK (id, length, the slot owner, the status
// bits) with v2::uplink_frame and relays it verbatim as TELEMETRY_V2, or counts it.
//
// Input: per window, records [op][len][len bytes] (until the window is full or the input ends):
//   op bits 0..5: wait (op & 63) * 20 us before the packet;
//   op bit 6:     "shaped": the bytes go behind a correct UPLINK header (id 0x15, the robot of
//                 slot (len & 3), the status byte masked to defined bits) and are cut/padded to
//                 UPLINK_SIZE, so the fuzzer easily reaches the relay (the tag is never checked
//                 here: the gateway cannot);
//   op bit 7:     end this window after the packet.
// Invariants, after every poll (a violation traps):
//   I1 every byte the gateway writes decodes as a valid frame of a gateway -> host message (the
//      decoder counts no error), and each TELEMETRY_V2/LINK_STATS/ERROR payload decodes in range;
//   I2 every TELEMETRY_V2 is byte for byte one UPLINK the radio delivered in that window (its
//      bytes after the id), names a team robot that had a slot, and at most one per slot and
//      window (nothing invented, nothing altered, nothing relayed twice);
//   I3 every packet the radio delivered is counted exactly once: v2_uplinks + v2_bad_uplinks ==
//      delivered, and v2_uplinks == the TELEMETRY_V2 frames the host got;
//   I4 every GROUP body the gateway broadcast carries the host's units verbatim (keyless relay:
//      the 14 bytes of each unit, trailer included, are the ones the host put in the batch).
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <new>

#include "sim.h"

using namespace fwsim;
using namespace daftc::fw::v2;

namespace {

constexpr uint8_t ROBOTS = 4u;
constexpr uint8_t MAX_PER_WINDOW = 8u;

struct FuzzRadio : public RadioPort {
    SimClock* clock = nullptr;
    const uint8_t* data = nullptr;
    size_t size = 0;
    size_t pos = 0;
    uint8_t units[ROBOTS][UNIT_SIZE];  // what the host sent this tick, per robot
    bool unit_valid[ROBOTS] = {false, false, false, false};
    uint8_t slot_robot[32];             // from the GROUPs of this tick
    uint8_t window[MAX_PER_WINDOW][RADIO_MAX_PAYLOAD];
    uint8_t window_len[MAX_PER_WINDOW];
    uint8_t n_window = 0;
    bool relayed_slot[32];
    uint32_t delivered = 0;

    bool configure(const RadioSettings&) override { return true; }
    void transact(const uint8_t*, const uint8_t*, uint8_t, uint32_t, const IdleHook*,
                  RadioResult* out) override {
        out->acked = false;
        out->timed_out = true;
        out->ack_len = 0;
    }
    bool broadcast(const uint8_t* address, const uint8_t* const* bodies, const uint8_t* lens,
                   uint8_t count, const IdleHook*) override {
        if (address[4] != BROADCAST_ADDRESS_BYTE) __builtin_trap();
        for (uint8_t k = 0; k < count; ++k) {
            if (lens[k] < GROUP_HEADER + UNIT_SIZE || lens[k] > GROUP_MAX) __builtin_trap();
            if (bodies[k][0] != MSG_GROUP) __builtin_trap();
            const uint8_t slot0 = bodies[k][3];
            const uint8_t nu = static_cast<uint8_t>((lens[k] - GROUP_HEADER) / UNIT_SIZE);
            for (uint8_t j = 0; j < nu; ++j) {
                const uint8_t* u = bodies[k] + GROUP_HEADER + j * UNIT_SIZE;
                const uint8_t r = u[0];
                // I4: a unit of a team robot, exactly as the host sent it
                if (r >= ROBOTS || !unit_valid[r]) __builtin_trap();
                if (memcmp(u, units[r], UNIT_SIZE) != 0) __builtin_trap();
                if (slot0 != NO_SLOT && slot0 + j < 32) slot_robot[slot0 + j] = r;
            }
        }
        clock->now_ns += 200000u;  // SPI + air, roughly
        return true;
    }
    void listen(const uint8_t* address, uint32_t until_us, const IdleHook* idle,
                const PacketSink* sink) override {
        if (address[4] != GATEWAY_ADDRESS_BYTE) __builtin_trap();
        n_window = 0;
        memset(relayed_slot, 0, sizeof relayed_slot);
        while (pos + 2u <= size && n_window < MAX_PER_WINDOW) {
            const uint8_t op = data[pos++];
            uint8_t len = data[pos++];
            uint8_t* b = window[n_window];
            if ((op & 0x40u) != 0u) {  // shaped: a plausible UPLINK for the slot (len & 3)
                const uint8_t slot = static_cast<uint8_t>(len & 3u);
                b[0] = MSG_UPLINK;
                b[1] = slot_robot[slot];
                uint8_t take = static_cast<uint8_t>(UPLINK_SIZE - 2u);
                if (take > size - pos) take = static_cast<uint8_t>(size - pos);
                memset(b + 2, 0, UPLINK_SIZE - 2u);
                memcpy(b + 2, data + pos, take);
                pos += take;
                b[1u + TELEMETRY_FIELDS] &= TELEMETRY_STATUS_MASK;
                len = UPLINK_SIZE;
            } else {
                if (len > RADIO_MAX_PAYLOAD) len = RADIO_MAX_PAYLOAD;
                if (len > size - pos) len = static_cast<uint8_t>(size - pos);
                memcpy(b, data + pos, len);
                pos += len;
            }
            window_len[n_window] = len;
            clock->now_ns += static_cast<uint64_t>(op & 63u) * 20000u + 90000u;
            ++n_window;
            ++delivered;
            sink->fn(sink->ctx, b, len, clock->micros());
            if ((op & 0x80u) != 0u || clock->micros() >= until_us) break;
        }
        while (clock->micros() < until_us) {
            const uint64_t before = clock->now_ns;
            if (idle != nullptr) (*idle)();
            if (clock->now_ns == before) clock->now_ns += 10000u;
        }
    }
};

struct V2FuzzWorld {
    SimClock clock;
    SimSerial serial;
    FuzzRadio radio;
    Gateway gateway{clock, serial, radio};
    FrameDecoder dec;
    size_t consumed = 0;
    uint32_t telemetry_v2 = 0;
};

void send(V2FuzzWorld& w, uint64_t t_ns, uint8_t id, const uint8_t* payload, size_t len) {
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = 0;
    if (frame_encode(id, payload, len, f, sizeof f, &n) != STATUS_OK) __builtin_trap();
    w.serial.host_write_at(t_ns, f, n);
}

void host_tick(V2FuzzWorld& w, uint16_t k, uint64_t t_ns) {
    uint8_t p[COMMAND_BATCH_PAYLOAD_SIZE];
    p[0] = BATCH_FIRST;
    for (uint8_t r = 0; r < ROBOTS; ++r) {
        CommandUnit u;
        memset(&u, 0, sizeof u);
        u.robot = r;
        u.duty_left = static_cast<int16_t>(k % 200);
        u.duty_right = static_cast<int16_t>(-(k % 100));
        u.flags = COMMAND_FLAG_ENABLE;
        u.expiry_ms = 100u;
        u.ctr_lo = k;
        for (uint8_t i = 0; i < 4u; ++i) u.tag[i] = static_cast<uint8_t>(k * 7u + r + i);
        unit_encode(u, p + 1 + r * UNIT_SIZE);
        memcpy(w.radio.units[r], p + 1 + r * UNIT_SIZE, UNIT_SIZE);
        w.radio.unit_valid[r] = true;
    }
    send(w, t_ns, MSG_COMMAND_BATCH, p, sizeof p);
}

bool in_window(const FuzzRadio& radio, const uint8_t* payload) {
    for (uint8_t i = 0; i < radio.n_window; ++i) {
        if (radio.window_len[i] == UPLINK_SIZE && radio.window[i][0] == MSG_UPLINK &&
            memcmp(radio.window[i] + 1, payload, TELEMETRY_V2_PAYLOAD) == 0) {
            return true;
        }
    }
    return false;
}

void check_output(V2FuzzWorld& w) {
    while (w.consumed < w.serial.n_out) {
        uint8_t id = 0;
        const uint8_t* p = nullptr;
        size_t len = 0;
        const Status st = frame_decoder_push(&w.dec, w.serial.out[w.consumed++], &id, &p, &len);
        if (st == STATUS_NEED_MORE) continue;
        if (st != STATUS_OK) __builtin_trap();  // I1
        if (id == MSG_TELEMETRY_V2) {
            TelemetryV2 t;
            if (telemetry_v2_decode(p, len, &t) != STATUS_OK) __builtin_trap();  // I1
            if (t.robot >= ROBOTS) __builtin_trap();                            // I2
            if (!in_window(w.radio, p)) __builtin_trap();                       // I2
            uint8_t slot = 0xFFu;
            for (uint8_t k = 0; k < 32u; ++k) {
                if (w.radio.slot_robot[k] == t.robot) {
                    slot = k;
                    break;
                }
            }
            if (slot == 0xFFu || w.radio.relayed_slot[slot]) __builtin_trap();  // I2
            w.radio.relayed_slot[slot] = true;
            ++w.telemetry_v2;
        } else if (id == MSG_LINK_STATS) {
            LinkStats m;
            if (link_stats_decode(p, len, &m) != STATUS_OK) __builtin_trap();
        } else if (id == MSG_ERROR) {
            Error e;
            if (error_decode(p, len, &e) != STATUS_OK) __builtin_trap();
        } else if (id == MSG_READY) {
            Ready r;
            if (ready_decode(p, len, &r) != STATUS_OK) __builtin_trap();
        } else {
            __builtin_trap();  // I1: nothing else travels gateway -> host here
        }
    }
    const GatewayCounters& c = w.gateway.counters();
    if (static_cast<uint32_t>(c.v2_uplinks) + c.v2_bad_uplinks != w.radio.delivered)
        __builtin_trap();  // I3
    if (c.v2_uplinks != w.telemetry_v2 + c.tx_dropped) __builtin_trap();  // I3
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    static V2FuzzWorld* world = new V2FuzzWorld();  // ~3 MB of simulated serial: built once
    V2FuzzWorld& w = *world;
    w.~V2FuzzWorld();
    new (&w) V2FuzzWorld;  // default-init: the big serial buffers stay as they are (their counts are 0)
    w.serial.clock = &w.clock;
    w.radio.clock = &w.clock;
    w.radio.data = data;
    w.radio.size = size;
    memset(w.radio.slot_robot, NO_ROBOT, sizeof w.radio.slot_robot);
    frame_decoder_init(&w.dec);
    w.gateway.begin();
    Config c;
    c.channel = 76;
    c.data_rate = DATA_RATE_RATE_2MBPS;
    c.tick_us = 10000;
    c.retries = 2;
    c.retry_delay = 1;
    c.robot_mask = (1u << ROBOTS) - 1u;
    c.address_base[0] = DAFTC_ADDRESS_BASE0;
    c.address_base[1] = DAFTC_ADDRESS_BASE1;
    c.address_base[2] = DAFTC_ADDRESS_BASE2;
    c.address_base[3] = DAFTC_ADDRESS_BASE3;
    uint8_t p[CONFIG_PAYLOAD_SIZE];
    size_t n = 0;
    config_encode(c, p, sizeof p, &n);
    send(w, 1000000u, MSG_CONFIG, p, n);
    // ticks until the input is used up (at most 64), then one more to flush the last window
    uint16_t k = 1;
    const uint64_t end_limit = 10000000ull + 10000000ull * 66u;
    uint64_t next_tick = 10000000ull;
    while (w.clock.now_ns < end_limit) {
        if (w.clock.now_ns >= next_tick && k <= 64u) {
            if (w.radio.pos >= size && k > 2u) break;
            host_tick(w, k, next_tick);
            ++k;
            next_tick += 10000000ull;
        }
        const uint64_t before = w.clock.now_ns;
        w.gateway.poll();
        check_output(w);
        if (w.clock.now_ns == before) w.clock.now_ns += 10000u;
    }
    check_output(w);
    if (getenv("DAFTC_FUZZ_REPORT") != nullptr) {  // tests/firmware/test_auth_fuzz.py
        fprintf(stderr, "delivered=%u relayed=%u bad=%u\n", static_cast<unsigned>(w.radio.delivered),
                static_cast<unsigned>(w.telemetry_v2),
                static_cast<unsigned>(w.gateway.counters().v2_bad_uplinks));
    }
    return 0;
}
