// sim.h: a simulated world for the firmware logic on the host, in simulated time.
//
//   SimClock   nanosecond clock; micros()/millis() derived from it.
//   SimSerial  the gateway's USB-serial: host bytes arrive at the line rate (10-bit frames) at
//              scheduled times into a bounded ring of the same capacity as the AVR's (255 bytes
//              for Arduino's 256-byte ring); a byte arriving at a full ring is lost and counted.
//              Reading a byte and writing a frame cost simulated CPU time (the AVR's work).
//   SimRadio   nRF24L01 + robots: each transaction advances the clock (the modelled time, or
//              the worst case: "the radio blocks"), delivers the body to a Robot (the real robot
//              logic) and returns its preloaded ACK payload, then lets it preload the next one.
//              In the modelled mode the SPI part keeps the CPU busy and the idle hook runs
//              during the air time only; checked against the real images in the issue-7
//              simavr harness (firmware/simavr): 12 robots are all served every tick from an
//              18 ms tick on, 6 robots at 10 ms.
//   World      all of the above around a Gateway; step_until() runs the gateway loop.
// Host-side helpers encode frames and decode the gateway's output with the same protocol header.
// Everything is fixed-size (static arrays) and deterministic.
#ifndef DAFTC_FW_TEST_SIM_H
#define DAFTC_FW_TEST_SIM_H

#include <stdint.h>
#include <string.h>

#include <new>

#include "daftc_protocol.h"
#include "gateway.h"
#include "radio_timing.h"
#include "robot.h"

namespace fwsim {

using namespace daftc;
using namespace daftc::fw;

struct SimClock : public Clock {
    uint64_t now_ns = 0;
    uint32_t micros() override { return static_cast<uint32_t>(now_ns / 1000u); }
    uint32_t millis() override { return static_cast<uint32_t>(now_ns / 1000000u); }
    void advance_ns(uint64_t ns) { now_ns += ns; }
};

class SimSerial : public SerialPort {
public:
    static constexpr size_t MAX_IN = 1u << 19;
    static constexpr size_t MAX_OUT = 1u << 20;
    SimClock* clock = nullptr;
    uint32_t ring_cap = 255u;          // Arduino: SERIAL_RX_BUFFER_SIZE - 1
    uint64_t byte_ns = 10000u;         // 1 Mbaud, 8N1: 10 bits per byte
    // CPU costs measured on the AVR by `make cycles` (tools/cycle_bench.cpp in simavr, -Os):
    // a COMMAND frame costs 4,049 cycles to drain and handle (253 per byte) plus the driver's
    // read (~11) and RX ISR (~57) per byte -> ~321 cycles = 20 us per byte; a tick costs 7,085
    // cycles per robot (radio body, accounting, TELEMETRY decode + frame encode) plus the driver
    // (~27 per byte queued, ~45 in the UDRE ISR) for its 30 bytes -> ~9,300 cycles = 580 us,
    // charged to each frame written.
    uint64_t read_cost_ns = 20000u;
    uint64_t write_cost_ns = 580000u;

    // host -> gateway
    uint8_t in_byte[MAX_IN];
    uint64_t in_t[MAX_IN];
    size_t n_in = 0, next_in = 0;
    uint64_t line_free_ns = 0;
    uint8_t ring[1024];
    uint32_t ring_head = 0, ring_count = 0, ring_max = 0;
    uint32_t overruns_total = 0, overruns_pending = 0;
    // gateway -> host
    uint8_t out[MAX_OUT];
    size_t n_out = 0;

    // Schedules host bytes that start on the line at t_ns (or when the line is free).
    void host_write_at(uint64_t t_ns, const uint8_t* d, size_t n) {
        uint64_t t = t_ns > line_free_ns ? t_ns : line_free_ns;
        for (size_t i = 0; i < n && n_in < MAX_IN; ++i) {
            t += byte_ns;
            in_byte[n_in] = d[i];
            in_t[n_in] = t;  // received when its stop bit ends
            ++n_in;
        }
        line_free_ns = t;
    }
    void pump() {
        while (next_in < n_in && in_t[next_in] <= clock->now_ns) {
            if (ring_count < ring_cap) {
                ring[(ring_head + ring_count) % 1024u] = in_byte[next_in];
                ++ring_count;
                if (ring_count > ring_max) ring_max = ring_count;
            } else {
                ++overruns_total;
                ++overruns_pending;
            }
            ++next_in;
        }
    }
    int16_t read() override {
        pump();
        if (ring_count == 0u) return -1;
        const uint8_t b = ring[ring_head];
        ring_head = (ring_head + 1u) % 1024u;
        --ring_count;
        clock->advance_ns(read_cost_ns);
        return b;
    }
    size_t write(const uint8_t* data, size_t len) override {
        clock->advance_ns(write_cost_ns);
        size_t i = 0;
        for (; i < len && n_out < MAX_OUT; ++i) out[n_out++] = data[i];
        return i;
    }
    uint16_t take_overruns() override {
        pump();
        const uint16_t n = static_cast<uint16_t>(overruns_pending);
        overruns_pending = 0u;
        return n;
    }
    bool all_delivered() const { return next_in == n_in && ring_count == 0u; }
};

enum RadioMode : uint8_t {
    RADIO_MODELLED = 0,  // an ACKed transaction takes radio_ok_us, a lost one the worst case
    RADIO_BLOCK_WORST,   // every transaction blocks for the worst case (no idle calls)
};

struct SimRobot {
    Robot robot;
    Sensors sensors;
    bool present = false;
    bool alive = true;
    uint8_t ack[RADIO_MAX_PAYLOAD];
    uint8_t ack_len = 0;
    uint32_t commands = 0;  // COMMAND bodies received
    uint32_t estops = 0;    // ESTOP bodies received
    uint16_t last_seq_rx = 0;
    uint16_t last_expiry_rx = 0;
    uint64_t last_rx_ns = 0;
};

class SimRadio : public RadioPort {
public:
    SimClock* clock = nullptr;
    RadioMode mode = RADIO_MODELLED;
    bool call_idle = true;
    RadioSettings settings;
    uint8_t base[4] = {DAFTC_ADDRESS_BASE0, DAFTC_ADDRESS_BASE1, DAFTC_ADDRESS_BASE2,
                       DAFTC_ADDRESS_BASE3};
    SimRobot robots[32];
    uint32_t transactions = 0;
    uint32_t configures = 0;
    uint64_t max_transaction_ns = 0;
    // Observer of every body a robot receives (robot, body, len), for the tests' checks.
    void (*on_body)(void* ctx, uint8_t robot, const uint8_t* body, uint8_t len) = nullptr;
    void* on_body_ctx = nullptr;

    void add_robot(uint8_t id) {
        SimRobot& r = robots[id];
        r.present = true;
        r.alive = true;
        r.robot.init(id, 0u, DAFTC_FAILSAFE_MS,
                     CAPABILITIES_RADIO | CAPABILITIES_MOTORS | CAPABILITIES_IMU |
                         CAPABILITIES_ENCODERS);
        r.sensors = Sensors();
        r.sensors.imu_ok = true;
        r.sensors.accel[2] = 16384;
        r.sensors.gyro[2] = static_cast<int16_t>(id);
        r.sensors.battery = 150;
        r.sensors.sample_ms = clock->millis();
        r.ack_len = r.robot.build_ack(r.sensors, r.ack, sizeof r.ack);
    }

    bool configure(const RadioSettings& s) override {
        settings = s;
        ++configures;
        return true;
    }

    void transact(const uint8_t* address, const uint8_t* body, uint8_t len, uint32_t timeout_us,
                  const IdleHook* idle, RadioResult* out) override {
        ++transactions;
        const uint32_t worst = timeout_us - GATEWAY_RADIO_MARGIN_US;
        SimRobot* r = nullptr;
        if (memcmp(address, base, 4) == 0 && address[4] < 32u && robots[address[4]].present) {
            r = &robots[address[4]];
        }
        const bool acked = r != nullptr && r->alive;
        uint64_t dt_us = worst;
        if (mode == RADIO_MODELLED && acked) {
            dt_us = radio_ok_us(settings.data_rate, len, r->ack_len);
        }
        // The robot hears the packet at the start; its ACK carries what it had preloaded.
        const uint32_t rx_ms = clock->millis();
        out->acked = acked;
        out->timed_out = false;
        out->arc = 0u;
        out->rpd = acked ? 1u : 0u;
        out->ack_len = 0u;
        if (acked) {
            memcpy(out->ack, r->ack, r->ack_len);
            out->ack_len = r->ack_len;
            const uint8_t id = address[4];
            if (len > 0u && body[0] == MSG_COMMAND) {
                ++r->commands;
                Command c;
                if (command_radio_decode(body, len, &c) == STATUS_OK) {
                    r->last_seq_rx = c.seq;
                    r->last_expiry_rx = c.expiry_ms;
                }
            } else if (len > 0u && body[0] == MSG_ESTOP) {
                ++r->estops;
            }
            r->last_rx_ns = clock->now_ns;
            if (on_body != nullptr) on_body(on_body_ctx, id, body, len);
            r->robot.on_radio(body, len, rx_ms);
            r->sensors.sample_ms = rx_ms;
            r->ack_len = r->robot.build_ack(r->sensors, r->ack, sizeof r->ack);
        } else {
            out->arc = settings.retries;
        }
        const uint64_t start = clock->now_ns;
        const uint64_t end = start + dt_us * 1000u;
        if (call_idle && mode == RADIO_MODELLED && idle != nullptr) {
            // the SPI work (address, payload, status polls, ACK read) keeps the CPU busy; only
            // the wait for the air leaves it to the idle hook
            clock->advance_ns(static_cast<uint64_t>(RADIO_SPI_OVERHEAD_US) * 1000u);
            while (clock->now_ns + 50000u < end) {  // poll the STATUS register every ~50 us
                clock->advance_ns(50000u);
                (*idle)();
            }
        }
        if (clock->now_ns < end) clock->now_ns = end;
        if (clock->now_ns - start > max_transaction_ns) max_transaction_ns = clock->now_ns - start;
    }
};

// ---- host side -------------------------------------------------------------------------------

inline size_t encode_command(uint8_t robot, uint16_t seq, int16_t dl, int16_t dr, uint8_t flags,
                             uint16_t expiry, uint8_t* out) {
    Command c;
    c.robot = robot;
    c.seq = seq;
    c.duty_left = dl;
    c.duty_right = dr;
    c.flags = flags;
    c.expiry_ms = expiry;
    size_t n = 0;
    if (command_frame_encode(c, out, MAX_ENCODED_FRAME, &n) != STATUS_OK) return 0;
    return n;
}

inline size_t encode_config(uint32_t mask, uint16_t tick_us, uint8_t retries, uint8_t retry_delay,
                            uint8_t* out) {
    Config c;
    c.channel = DAFTC_RF_CHANNEL;
    c.data_rate = DATA_RATE_RATE_2MBPS;
    c.tick_us = tick_us;
    c.retries = retries;
    c.retry_delay = retry_delay;
    c.robot_mask = mask;
    c.address_base[0] = DAFTC_ADDRESS_BASE0;
    c.address_base[1] = DAFTC_ADDRESS_BASE1;
    c.address_base[2] = DAFTC_ADDRESS_BASE2;
    c.address_base[3] = DAFTC_ADDRESS_BASE3;
    size_t n = 0;
    if (config_frame_encode(c, out, MAX_ENCODED_FRAME, &n) != STATUS_OK) return 0;
    return n;
}

// What the host received from the gateway.
struct HostView {
    FrameDecoder dec;
    uint32_t by_id[256];
    uint32_t telemetry_per_robot[32];
    Telemetry last_telemetry[32];
    uint32_t link_stats_per_robot[32];
    LinkStats last_link_stats[32];
    Error errors[64];
    uint32_t n_errors = 0;
    Ready last_ready;
    uint32_t bad = 0;  // frames that failed to decode or range-check
    size_t consumed = 0;

    HostView() { reset(); }
    void reset() {
        frame_decoder_init(&dec);
        memset(by_id, 0, sizeof by_id);
        memset(telemetry_per_robot, 0, sizeof telemetry_per_robot);
        memset(link_stats_per_robot, 0, sizeof link_stats_per_robot);
        n_errors = 0;
        bad = 0;
        consumed = 0;
    }
    void feed(const SimSerial& s) {
        for (; consumed < s.n_out; ++consumed) {
            uint8_t id = 0;
            const uint8_t* p = nullptr;
            size_t len = 0;
            const Status st = frame_decoder_push(&dec, s.out[consumed], &id, &p, &len);
            if (st == STATUS_NEED_MORE) continue;
            if (st != STATUS_OK) {
                ++bad;
                continue;
            }
            ++by_id[id];
            if (id == MSG_TELEMETRY) {
                Telemetry t;
                if (telemetry_decode(p, len, &t) != STATUS_OK) {
                    ++bad;
                    continue;
                }
                ++telemetry_per_robot[t.robot];
                last_telemetry[t.robot] = t;
            } else if (id == MSG_LINK_STATS) {
                LinkStats m;
                if (link_stats_decode(p, len, &m) != STATUS_OK) {
                    ++bad;
                    continue;
                }
                ++link_stats_per_robot[m.robot];
                last_link_stats[m.robot] = m;
            } else if (id == MSG_ERROR) {
                Error e;
                if (error_decode(p, len, &e) != STATUS_OK) {
                    ++bad;
                    continue;
                }
                if (n_errors < 64u) errors[n_errors] = e;
                ++n_errors;
            } else if (id == MSG_READY) {
                if (ready_decode(p, len, &last_ready) != STATUS_OK) ++bad;
            }
        }
    }
};

struct World {
    SimClock clock;
    SimSerial serial;
    SimRadio radio;
    Gateway gateway;
    HostView host;
    uint64_t loop_ns = 10000u;  // an idle pass of loop() (10 us)

    World() : gateway(clock, serial, radio) {
        serial.clock = &clock;
        radio.clock = &clock;
    }
    void begin() { gateway.begin(); }
    void step_until(uint64_t t_ns) {
        while (clock.now_ns < t_ns) {
            const uint64_t before = clock.now_ns;
            gateway.poll();
            if (clock.now_ns == before) clock.advance_ns(loop_ns);
        }
        host.feed(serial);
        // the robots' own loop() re-evaluates their safety state continuously
        for (uint8_t i = 0; i < 32u; ++i) {
            if (radio.robots[i].present) radio.robots[i].robot.update(clock.millis());
        }
    }
    void send_at(uint64_t t_ns, const uint8_t* frame, size_t n) {
        serial.host_write_at(t_ns, frame, n);
    }
};

// A fresh World in static storage (it is megabytes: never on the stack, and no heap).
inline World& fresh_world() {
    alignas(World) static unsigned char storage[sizeof(World)];
    static World* w = nullptr;
    if (w != nullptr) w->~World();
    w = new (storage) World();
    return *w;
}

}  // namespace fwsim

#endif  // DAFTC_FW_TEST_SIM_H
