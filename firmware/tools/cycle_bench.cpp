// cycle_bench.cpp: an AVR program that measures the gateway logic's CPU cycles per tick, run in
// simavr by tools/measure_cycles.sh (`make cycles`).
//
// It links the real Gateway (src/logic) and the firmware's UART driver (src/hw/uart.cpp): host
// bytes come from a RAM queue (the cost of the driver's read() is measured separately,
// "uart_read_empty_100"); output goes to a RAM sink (the cost of uart::write() is measured
// separately, "uart_write_30").  The radio answers
// at once (ACK with a TELEMETRY payload, one idle call), so what is counted is the CPU work of a
// tick: draining and decoding N COMMAND frames, building N radio bodies, relaying N TELEMETRY
// frames, one LINK_STATS.  SPI and air time are added by analysis (firmware/README.md).
// Cycles come from Timer1 at clk/8 (8-cycle steps); the stack high-water mark from boot.cpp's
// canary.
#include <Arduino.h>
#include <avr/sleep.h>

#include "boot.h"
#include "gateway.h"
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
    uint8_t q[196];  // 12 COMMAND frames (192 B): the bench has ~no stack margin (stack_unused_bytes)
    uint16_t head = 0, tail = 0;
    int16_t read() override { return head == tail ? -1 : q[head++]; }
    uint8_t peek(const uint8_t** run) override {  // the queue in place, like the UART ring
        *run = q + head;
        const uint16_t n = static_cast<uint16_t>(tail - head);
        return static_cast<uint8_t>(n > 255u ? 255u : n);
    }
    void consume(uint8_t k) override { head = static_cast<uint16_t>(head + k); }
    // Output goes to a RAM sink: with a radio that answers at once the tick would only measure
    // the line rate.  Queueing into the driver is measured separately ("uart_write_30").
    uint8_t sink[64];
    uint32_t out_bytes = 0;
    size_t write(const uint8_t* d, size_t n) override {
        for (size_t i = 0; i < n; ++i) sink[i & 63u] = d[i];
        out_bytes += n;
        return n;
    }
    uint16_t take_overruns() override { return 0u; }
    void push(const uint8_t* d, size_t n) {
        if (head == tail) head = tail = 0;
        for (size_t i = 0; i < n && tail < sizeof q; ++i) q[tail++] = d[i];
    }
};

class BenchRadio : public RadioPort {
public:
    uint8_t ack[TELEMETRY_RADIO_BODY_SIZE];
    uint16_t calls = 0;
    bool configure(const RadioSettings&) override { return true; }
    void transact(const uint8_t*, const uint8_t*, uint8_t, uint32_t, const IdleHook* idle,
                  RadioResult* out) override {
        ++calls;
        if (idle != nullptr) (*idle)();
        out->acked = true;
        out->timed_out = false;
        out->arc = 0u;
        out->rpd = 1u;
        for (uint8_t i = 0; i < sizeof ack; ++i) out->ack[i] = ack[i];
        out->ack_len = sizeof ack;
    }
};

uint16_t g_sp_at_poll = 0xFFFFu;  // lowest stack pointer seen right before Gateway::poll()
extern "C" uint8_t __heap_start;

BenchClock g_clock;
BenchSerial g_serial;
BenchRadio g_radio;
Gateway g_gateway(g_clock, g_serial, g_radio);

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
    c.robot_mask = (n >= 32u) ? 0xFFFFFFFFUL : ((1UL << n) - 1UL);
    for (uint8_t i = 0; i < 4; ++i) c.address_base[i] = 0x10u;
    if (config_frame_encode(c, f, sizeof f, &len) != STATUS_OK) return;
    g_serial.push(f, len);
    for (uint8_t i = 0; i < 3; ++i) g_gateway.poll();  // applies the CONFIG
    uart::flush();
    uint32_t total_tick = 0, total_drain = 0;
    const uint8_t ROUNDS = 4;
    for (uint8_t round = 0; round < ROUNDS; ++round) {
        // one tick's host traffic: a COMMAND per robot
        for (uint8_t i = 0; i < n; ++i) {
            Command m;
            m.robot = i;
            m.seq = static_cast<uint16_t>(round + 1u);
            m.duty_left = 100;
            m.duty_right = -100;
            m.flags = COMMAND_FLAG_ENABLE;
            m.expiry_ms = 100;
            if (command_frame_encode(m, f, sizeof f, &len) != STATUS_OK) return;
            g_serial.push(f, len);
        }
        uart::flush();
        // the drain alone
        uint16_t a = t1();
        g_gateway.drain_serial();
        uint16_t b = t1();
        total_drain += static_cast<uint16_t>(b - a);
        // a whole tick (waits until it is due, then the tick itself)
        const uint32_t ticks0 = g_gateway.counters().ticks;
        while (g_gateway.counters().ticks == ticks0) {
            if (SP < g_sp_at_poll) g_sp_at_poll = SP;
            a = t1();
            g_gateway.poll();
            b = t1();
        }
        total_tick += static_cast<uint16_t>(b - a);
        uart::flush();
    }
    print_line("drain", n, total_drain * 8UL / ROUNDS);
    print_line("tick", n, total_tick * 8UL / ROUNDS);
}

__attribute__((noinline)) void bench_framing() {
    // the protocol header's framing alone: encode a TELEMETRY frame, CRC of 26 bytes.  (Decoding
    // is measured by "drain": calling frame_decoder_push from here too would change how LTO
    // inlines it into the gateway.)
    uint8_t payload[TELEMETRY_PAYLOAD_SIZE];
    for (uint8_t i = 0; i < sizeof payload; ++i) payload[i] = static_cast<uint8_t>(i * 7u);
    uint8_t out[MAX_ENCODED_FRAME];
    size_t n = 0;
    uint16_t a = t1();
    const Status st = frame_encode(MSG_TELEMETRY, payload, sizeof payload, out, sizeof out, &n);
    uint16_t b = t1();
    if (st == STATUS_OK) print_line("frame_encode_telemetry", 0, static_cast<uint16_t>(b - a) * 8UL);
    uint8_t crcbuf[26];
    for (uint8_t i = 0; i < sizeof crcbuf; ++i) crcbuf[i] = i;
    a = t1();
    const uint16_t crc = crc16(crcbuf, sizeof crcbuf);
    b = t1();
    if (crc != 0u) print_line("crc16_26_bytes", 0, static_cast<uint16_t>(b - a) * 8UL);
}

}  // namespace

void setup() {
    uart::begin(1000000UL);
    TCCR1A = 0;
    TCCR1B = _BV(CS11);  // clk/8, free running
    Telemetry t = Telemetry();
    t.accel_z = 16384;
    size_t len = 0;
    if (telemetry_radio_encode(t, g_radio.ack, sizeof g_radio.ack, &len) != STATUS_OK) return;
    // the cost of an empty measurement
    uint16_t a = t1();
    uint16_t b = t1();
    print_line("empty", 0, static_cast<uint16_t>(b - a) * 8UL);
    // queueing one TELEMETRY-sized frame (30 bytes) into the empty TX ring
    uint8_t frame[30];
    for (uint8_t i = 0; i < sizeof frame; ++i) frame[i] = static_cast<uint8_t>(i + 1u);
    uart::flush();
    a = t1();
    uart::write(frame, sizeof frame);
    b = t1();
    print_line("uart_write_30", 0, static_cast<uint16_t>(b - a) * 8UL);
    uart::flush();
    // fetching 100 bytes from the RX ring costs like read() on an empty ring plus the copy;
    // an empty read() is measured (the ring is filled only by the ISR)
    a = t1();
    for (uint8_t i = 0; i < 100u; ++i) (void)uart::read();
    b = t1();
    print_line("uart_read_empty_100", 0, static_cast<uint16_t>(b - a) * 8UL);
    bench_framing();
    bench(4);
    bench(12);
    print_line("stack_unused_bytes", 0, stack_unused_bytes());
    // stack used by Gateway::poll() and below (the gateway's own depth, without the bench's
    // frames above it): from the stack pointer at the call down to the deepest byte written
    const uint16_t lowest = static_cast<uint16_t>(reinterpret_cast<uintptr_t>(&__heap_start) +
                                                  stack_unused_bytes());
    print_line("stack_bytes_below_poll", 0, static_cast<uint16_t>(g_sp_at_poll - lowest + 1u));
    print_str("done\n");
    uart::flush();
    cli();
    sleep_enable();
    sleep_cpu();
}

void loop() {}
