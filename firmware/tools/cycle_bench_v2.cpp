// cycle_bench_v2.cpp: the gateway logic's CPU cycles per tick in radio schedule v2 (issue 14),
// run in simavr by tools/measure_cycles.sh (`make cycles`), 16 robots (the real image's table).
//
// Like cycle_bench.cpp it links the real Gateway and counts the CPU work only: host bytes come
// from a RAM queue, output goes to a RAM sink, and the radio port answers at once.  Per tick of
// n robots it measures
//   v2_drain_batch     draining + decoding one COMMAND_BATCH frame (4 units) and its checks,
//                      (..._before_delimiter: its bytes up to the delimiter, the rest is the
//                      delimiter's frame checks and handle_command_batch),
//   v2_relay_batch     the poll() that packs its units into GROUP packets and hands them to the
//                      radio (the port's broadcast() itself is the driver's: see below),
//   v2_window          the telemetry window: n UPLINKs handed to the gateway as the radio hears
//                      them (checked, relayed as TELEMETRY_V2 frames) and the tick's LINK_STATS,
//                      (v2_window_sink: the UPLINKs' part),
//   v2_tick_logic      ceil(n/4) x (drain + relay) + window: the logic's share of a tick.
// What it does not run: the UART interrupts (~57 cycles per byte in, ~45 per byte out) and the
// SPI of the radio driver; firmware/README.md adds them by analysis, with their byte counts.
// Cycles come from Timer1 at clk/8 (8-cycle steps).
#include <Arduino.h>
#include <avr/sleep.h>

#include "boot.h"
#include "gateway.h"
#include "radio_v2.h"
#include "bench_print.h"
#include "uart.h"

using namespace daftc;
using namespace daftc::fw;

namespace {

class BenchClock : public Clock {
public:
    uint32_t micros() override { return ::micros(); }
    uint32_t millis() override { return ::millis(); }
};

class BenchSerial : public SerialPort {
public:
    // the bytes are read in place from the caller's frame buffer (no copy: this bench runs the
    // 16-robot gateway with the real UART rings in 2 KB, and its stack margin is small)
    const uint8_t* q = nullptr;
    uint8_t head = 0, tail = 0;
    int16_t read() override { return head == tail ? -1 : q[head++]; }
    uint8_t peek(const uint8_t** run) override {  // the queue in place, like the UART ring
        *run = q + head;
        return static_cast<uint8_t>(tail - head);
    }
    void consume(uint8_t k) override { head = static_cast<uint8_t>(head + k); }
    uint8_t sink[8];
    uint32_t out_bytes = 0;
    size_t write(const uint8_t* d, size_t n) override {
        for (size_t i = 0; i < n; ++i) sink[i & 7u] = d[i];
        out_bytes += n;
        return n;
    }
    uint16_t take_overruns() override { return 0u; }
    void push(const uint8_t* d, size_t n) {  // d must stay valid until it has been read
        q = d;
        head = 0;
        tail = static_cast<uint8_t>(n);
    }
};

class BenchRadio : public RadioPort {
public:
    uint8_t up[v2::UPLINK_SIZE];  // robot 0's UPLINK; the robot byte is patched per slot
    uint16_t broadcasts = 0;
    uint8_t packets = 0;
    const v2::TickAssembler* tick = nullptr;
    bool configure(const RadioSettings&) override { return true; }
    void transact(const uint8_t*, const uint8_t*, uint8_t, uint32_t, const IdleHook*,
                  RadioResult* out) override {
        out->acked = false;
        out->timed_out = true;
        out->ack_len = 0u;
    }
    bool broadcast(const uint8_t*, const uint8_t* const*, const uint8_t*, uint8_t n,
                   const IdleHook*) override {
        ++broadcasts;
        packets = static_cast<uint8_t>(packets + n);
        return true;
    }
    uint32_t listen_cycles = 0;  // the sink's share of v2_window (the rest: set-up, LINK_STATS)
    void listen(const uint8_t*, uint32_t, const IdleHook*, const PacketSink* sink) override {
        const uint16_t a = TCNT1;
        listen_body(sink);
        listen_cycles += static_cast<uint16_t>(TCNT1 - a);
    }
    void listen_body(const PacketSink* sink) {
        // every slot owner's UPLINK, each "heard" in its own slot
        for (uint8_t k = 0; k < DAFTC_DEFAULT_MAX_ROBOTS; ++k) {
            const uint8_t r = tick->slot_robot(k);
            if (r == v2::NO_ROBOT) continue;
            up[1] = r;
            sink->fn(sink->ctx, up, sizeof up,
                     tick->window_start_us() + static_cast<uint32_t>(k) * v2::SLOT_US + 200u);
        }
    }
};

BenchClock g_clock;
BenchSerial g_serial;
BenchRadio g_radio;
Gateway g_gateway(g_clock, g_serial, g_radio);
v2::NullAuth g_auth;

inline uint16_t t1() { return TCNT1; }

using bench_out::print_str;
using bench_out::print_u32;

void print_line(const char* what, uint8_t n, uint32_t cycles) {
    print_str(what);
    print_str(" robots=");
    print_u32(n);
    print_str(" cycles=");
    print_u32(cycles);
    print_str("\n");
    uart::flush();
}

// one COMMAND_BATCH frame for robots b..b+3 (those < n), ctr = seq
size_t batch_frame(uint8_t b, uint8_t n, uint16_t seq, uint8_t* f, size_t cap) {
    uint8_t p[v2::BATCH_PAYLOAD];
    p[0] = b == 0u ? v2::BATCH_FIRST : 0u;
    for (uint8_t j = 0; j < v2::BATCH_UNITS; ++j) {
        v2::CommandUnit u;
        u.robot = static_cast<uint8_t>(b + j);
        u.duty_left = 100;
        u.duty_right = -100;
        u.flags = COMMAND_FLAG_ENABLE;
        u.expiry_ms = 100u;
        u.ctr_lo = seq;
        for (uint8_t i = 0; i < 4u; ++i) u.tag[i] = 0u;
        uint8_t* o = p + 1u + j * v2::UNIT_SIZE;
        v2::unit_encode(u, o);
        if (b + j >= n) o[0] = v2::NO_ROBOT;
    }
    size_t len = 0;
    if (frame_encode(MSG_COMMAND_BATCH, p, sizeof p, f, cap, &len) != STATUS_OK) return 0u;
    return len;
}

void bench(uint8_t n) {
    g_gateway.begin();
    uint8_t f[MAX_ENCODED_FRAME];
    size_t len = 0;
    Config c;
    c.channel = 76;
    c.data_rate = DATA_RATE_RATE_2MBPS;
    c.tick_us = 10000;
    c.retries = 0;
    c.retry_delay = 1;
    c.robot_mask = (1UL << n) - 1UL;
    for (uint8_t i = 0; i < 4; ++i) c.address_base[i] = 0x10u;
    if (config_frame_encode(c, f, sizeof f, &len) != STATUS_OK) return;
    g_serial.push(f, len);
    for (uint8_t i = 0; i < 3; ++i) g_gateway.poll();
    uart::flush();
    // an UPLINK as robot 0 would send it (TELEMETRY fields, sealed by the null seam)
    Telemetry t = Telemetry();
    t.accel_z = 16384;
    uint8_t tb[TELEMETRY_RADIO_BODY_SIZE];
    if (telemetry_radio_encode(t, tb, sizeof tb, &len) != STATUS_OK) return;
    if (v2::uplink_pack(0u, tb, static_cast<uint8_t>(len), 0u, g_auth, g_radio.up, sizeof g_radio.up) !=
        v2::UPLINK_SIZE) {
        return;
    }
    g_radio.tick = &g_gateway.v2_tick();
    g_radio.listen_cycles = 0;
    g_serial.out_bytes = 0;
    uint32_t drain = 0, body = 0, relay = 0, window = 0, uplinks0 = 0, uplinks = 0;
    const uint8_t ROUNDS = 4;
    const uint8_t batches = static_cast<uint8_t>((n + 3u) / 4u);
    for (uint8_t round = 0; round < ROUNDS; ++round) {
        for (uint8_t b = 0; b < batches; ++b) {
            len = batch_frame(static_cast<uint8_t>(b * 4u), n, static_cast<uint16_t>(round + 1u), f,
                              sizeof f);
            // split at the delimiter: the bytes before it, then the delimiter (the frame's
            // checks and handling), both on the command -> PWM path
            g_serial.push(f, len - 1u);
            uint16_t a = t1();
            g_gateway.drain_serial();
            uint16_t z = t1();
            drain += static_cast<uint16_t>(z - a);
            body += static_cast<uint16_t>(z - a);
            g_serial.push(f + len - 1u, 1u);
            a = t1();
            g_gateway.drain_serial();
            z = t1();
            drain += static_cast<uint16_t>(z - a);
            const uint16_t bc = g_radio.broadcasts;
            a = t1();
            g_gateway.poll();  // relays the pending batch at once
            z = t1();
            if (g_radio.broadcasts != bc + 1u) return;
            relay += static_cast<uint16_t>(z - a);
        }
        uplinks0 = g_gateway.counters().v2_uplinks;
        const uint16_t ticks0 = g_gateway.counters().v2_ticks;
        uint16_t a = 0, z = 0;
        while (g_gateway.counters().v2_ticks == ticks0) {  // waits for the window, then runs it
            a = t1();
            g_gateway.poll();
            z = t1();
        }
        window += static_cast<uint16_t>(z - a);
        a = t1();
        g_gateway.poll();  // the window's LINK_STATS (sent once no batch waits)
        z = t1();
        window += static_cast<uint16_t>(z - a);
        uplinks += g_gateway.counters().v2_uplinks - uplinks0;
    }
    const uint32_t d = drain * 8UL / (ROUNDS * batches);
    const uint32_t r = relay * 8UL / (ROUNDS * batches);
    const uint32_t w = window * 8UL / ROUNDS;
    print_line("v2_drain_batch", n, d);
    print_line("v2_drain_batch_before_delimiter", n, body * 8UL / (ROUNDS * batches));
    print_line("v2_relay_batch", n, r);
    print_line("v2_window", n, w);
    print_line("v2_window_sink", n, g_radio.listen_cycles * 8UL / ROUNDS);
    print_line("v2_uplinks_relayed", n, uplinks / ROUNDS);
    print_line("v2_serial_out_bytes", n, g_serial.out_bytes / ROUNDS);
    print_line("v2_tick_logic", n, batches * (d + r) + w);
}

// Queueing one TELEMETRY_V2 frame (36 bytes) into the UART driver's TX ring.  (The decoder,
// the unit checks and uplink_frame are NOT timed here alone: a second caller would change how
// LTO inlines them into the gateway, which is what is measured.)
__attribute__((noinline)) void bench_pieces() {
    uint8_t fr[36];
    for (uint8_t i = 0; i < sizeof fr; ++i) fr[i] = static_cast<uint8_t>(i + 1u);
    uart::flush();
    const uint16_t a = t1();
    uart::write(fr, sizeof fr);
    const uint16_t z = t1();
    print_line("v2_uart_write_36", 0, static_cast<uint16_t>(z - a) * 8UL);
    uart::flush();
}

}  // namespace

void setup() {
    uart::begin(1000000UL);
    TCCR1A = 0;
    TCCR1B = _BV(CS11);  // clk/8, free running
    uint16_t a = t1();
    uint16_t b = t1();
    print_line("empty", 0, static_cast<uint16_t>(b - a) * 8UL);
    bench_pieces();
    bench(4);
    bench(16);
    print_line("stack_unused_bytes", 0, stack_unused_bytes());
    print_str("done\n");
    uart::flush();
    cli();
    sleep_enable();
    sleep_cpu();
}

void loop() {}
