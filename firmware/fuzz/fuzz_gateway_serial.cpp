// fuzz_gateway_serial.cpp: libFuzzer target for the gateway firmware's serial input path:
// the frame parser (the protocol header's decoder as the gateway drives it) and every message
// handler behind it, with the radio schedule and four robots (the real robot logic) running.
//
// The input is a little program of records, so the fuzzer reaches the deep states quickly:
//   op & 3 == 0: raw bytes      [0][len][len bytes]            (garbage, partial frames, 0x00s)
//   op & 3 == 1: a COMMAND      [1][10 payload bytes]          (CRC-valid, fields as given)
//   op & 3 == 2: any message    [2][id][payload bytes]         (CRC-valid, sized for the id)
//   op & 3 == 3: time / faults  [3][arg]  advance arg ms; bit 7 toggles robot (arg >> 5) & 3
// A CONFIG for robots 0..3 is sent first.  After every record the gateway runs; invariants are
// checked and a violation traps:
//   * the team never exceeds GATEWAY_MAX_ROBOTS and holds only addresses 0..31;
//   * every byte the gateway sends decodes as a valid, in-range frame;
//   * every radio body a robot receives is a valid body (COMMAND bodies range-checked, so no
//     expiry of 0 or past its end is ever sent);
//   * the serial decoder's counters never exceed the bytes pushed.
#include <stddef.h>
#include <stdint.h>

#include "sim.h"

using namespace fwsim;

namespace {

uint32_t g_bad_bodies = 0;

void on_body(void*, uint8_t, const uint8_t* body, uint8_t len) {
    uint8_t id = 0;
    if (radio_body_check(body, len, &id) != STATUS_OK) {
        ++g_bad_bodies;
        return;
    }
    if (id == MSG_COMMAND) {
        Command c;
        if (command_radio_decode(body, len, &c) != STATUS_OK) ++g_bad_bodies;
    } else if (id != MSG_ESTOP) {
        ++g_bad_bodies;
    }
}

void check(World& w, size_t pushed) {
    if (w.gateway.team_size() > GATEWAY_MAX_ROBOTS) __builtin_trap();
    for (uint8_t i = 0; i < w.gateway.team_size(); ++i) {
        if (w.gateway.slot(i)->robot > 31u) __builtin_trap();
    }
    if (w.host.bad != 0u) __builtin_trap();
    const DecoderCounters& h = w.host.dec.counters;
    if (h.cobs + h.oversize + h.crc + h.truncated + h.version + h.unknown_id + h.bad_length != 0)
        __builtin_trap();
    if (g_bad_bodies != 0u) __builtin_trap();
    const DecoderCounters& d = w.gateway.decoder_counters();
    const uint32_t counted = static_cast<uint32_t>(d.frames) + d.cobs + d.oversize + d.crc +
                             d.truncated + d.version + d.unknown_id + d.bad_length;
    if (counted > pushed) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    World& w = fresh_world();
    g_bad_bodies = 0;
    w.radio.on_body = &on_body;
    for (uint8_t i = 0; i < 4; ++i) w.radio.add_robot(i);
    w.begin();
    uint64_t t = 0;
    size_t pushed = 0;
    uint8_t f[MAX_ENCODED_FRAME];
    size_t n = encode_config(0x0Fu, 10000, 3, 1, f);
    w.send_at(t, f, n);
    pushed += n;
    size_t i = 0;
    while (i < size) {
        const uint8_t op = data[i++];
        switch (op & 3u) {
            case 0: {
                if (i >= size) break;
                size_t len = data[i++];
                if (len > size - i) len = size - i;
                w.send_at(t, data + i, len);
                pushed += len;
                i += len;
                break;
            }
            case 1: {
                uint8_t payload[COMMAND_PAYLOAD_SIZE] = {0};
                for (size_t k = 0; k < sizeof payload && i < size; ++k) payload[k] = data[i++];
                if (frame_encode(MSG_COMMAND, payload, sizeof payload, f, sizeof f, &n) ==
                    STATUS_OK) {
                    w.send_at(t, f, n);
                    pushed += n;
                }
                break;
            }
            case 2: {
                if (i >= size) break;
                const uint8_t id = data[i++];
                uint8_t payload[MAX_PAYLOAD] = {0};
                const size_t want = serial_payload_size(id);
                for (size_t k = 0; k < want && i < size; ++k) payload[k] = data[i++];
                if (want != 0u &&
                    frame_encode(id, payload, want, f, sizeof f, &n) == STATUS_OK) {
                    w.send_at(t, f, n);
                    pushed += n;
                }
                break;
            }
            default: {
                if (i >= size) break;
                const uint8_t arg = data[i++];
                t += static_cast<uint64_t>(arg & 0x1Fu) * 1000000u;
                if ((arg & 0x80u) != 0u) {
                    SimRobot& r = w.radio.robots[(arg >> 5) & 3u];
                    r.alive = !r.alive;
                }
                break;
            }
        }
        w.step_until(t + 1000000u);
        t = w.clock.now_ns;
        check(w, pushed);
    }
    w.step_until(t + 50000000u);
    check(w, pushed);
    return 0;
}
