// ports.h: the few interfaces between the host-testable logic and the hardware layer.
//
// The firmware implements them over Arduino's Serial, TMRh20's RF24 and millis()/micros()
// (src/hw/); the host tests implement them over simulated time (firmware/tests/).  No heap: every
// implementation is a static object.
#ifndef DAFTC_FW_PORTS_H
#define DAFTC_FW_PORTS_H

#include <stddef.h>
#include <stdint.h>

#include "daftc_protocol.h"

namespace daftc {
namespace fw {

class Clock {
public:
    virtual uint32_t micros() = 0;  // wraps every 2^32 us
    virtual uint32_t millis() = 0;  // wraps every 2^32 ms
protected:
    ~Clock() {}
};

class SerialPort {
public:
    virtual int16_t read() = 0;  // next received byte, or -1 when none is waiting
    virtual size_t write(const uint8_t* data, size_t len) = 0;  // bytes accepted
    // Receive bytes dropped because the receive buffer was full since the last call.
    virtual uint16_t take_overruns() = 0;
    // The received bytes waiting, in place and in order, as one contiguous run (*run valid until
    // consume() or read()); 0 when none is waiting.  consume(k) drops the first k of them
    // (k <= the run's length); bytes not consumed stay waiting.  The gateway drains the line with
    // these (radio schedule v2: no call per byte).  The default runs over read(), one byte at a
    // time; the UART driver gives its receive ring itself.
    virtual uint8_t peek(const uint8_t** run) {
        if (!stash_full_) {
            const int16_t b = read();
            if (b < 0) return 0u;
            stash_ = static_cast<uint8_t>(b);
            stash_full_ = true;
        }
        *run = &stash_;
        return 1u;
    }
    virtual void consume(uint8_t k) {
        if (k != 0u) stash_full_ = false;
    }
    // Bytes write() takes now without waiting (0xFFFF: not known, write() may wait).
    virtual uint16_t tx_free() { return 0xFFFFu; }
protected:
    SerialPort() : stash_(0u), stash_full_(false) {}
    ~SerialPort() {}
private:
    uint8_t stash_;
    bool stash_full_;
};

// Called by a radio port while it waits for the air (so the gateway can drain the serial line).
struct IdleHook {
    void (*fn)(void* ctx);
    void* ctx;
    void operator()() const { fn(ctx); }
};

struct RadioSettings {
    uint8_t channel;      // 0..125
    uint8_t data_rate;    // DATA_RATE_*
    uint8_t retries;      // ARC 0..15
    uint8_t retry_delay;  // ARD 0..15, (n + 1) * 250 us
};

struct RadioResult {
    bool acked;        // the robot acknowledged
    bool timed_out;    // neither TX_DS nor MAX_RT within the timeout (radio broken or absent)
    uint8_t arc;       // retransmissions used (ARC_CNT)
    uint8_t rpd;       // received power detector, 0 or 1
    uint8_t ack_len;   // bytes of ACK payload in ack (0: none)
    uint8_t ack[RADIO_MAX_PAYLOAD];
};

// Radio schedule v2: receives the packets a radio port hears while it listens.
struct PacketSink {
    void (*fn)(void* ctx, const uint8_t* body, uint8_t len, uint32_t at_us);
    void* ctx;
    // May be null.  A port calls it between packets while it listens; true ends the window
    // before until_us (the gateway: every slot answered, or the host's next tick has begun).
    bool (*done)(void* ctx);
    // May be null (= always).  False: the sink cannot take a packet without waiting (the gateway:
    // its serial TX ring has no room for a TELEMETRY_V2 frame); the port then leaves the packets
    // in the radio's RX FIFO (3 deep) and keeps calling idle and done until it can.
    bool (*ready)(void* ctx);
};

class RadioPort {
public:
    // false when the radio does not answer (absent or broken).
    virtual bool configure(const RadioSettings& s) = 0;
    // One bounded transaction to `address` (5 bytes, as written to TX_ADDR).  Must return within
    // about timeout_us; may call (*idle)() (if idle is not null) while it waits.
    virtual void transact(const uint8_t* address, const uint8_t* body, uint8_t len,
                          uint32_t timeout_us, const IdleHook* idle, RadioResult* out) = 0;
    // ---- radio schedule v2 (radio_v2.h); a port without it keeps these defaults ----
    // Sends n packets (bodies[k], lens[k] bytes) without ACK to `address`, back to back from the
    // TX FIFO (one TX settling).  Returns once they are in the FIFO and the transmission has
    // started (the air time overlaps the gateway's next work); a later broadcast or listen first
    // waits for the FIFO to empty.  false: not sent (no radio, or no v2 support).
    virtual bool broadcast(const uint8_t* address, const uint8_t* const* bodies,
                           const uint8_t* lens, uint8_t n, const IdleHook* idle) {
        (void)address;
        (void)bodies;
        (void)lens;
        (void)n;
        (void)idle;
        return false;
    }
    // Listens on `address` (auto-ack off) until micros() reaches until_us, handing every packet
    // to sink with the micros() it was read at; may call (*idle)() while nothing is waiting.
    virtual void listen(const uint8_t* address, uint32_t until_us, const IdleHook* idle,
                        const PacketSink* sink) {
        (void)address;
        (void)until_us;
        (void)idle;
        (void)sink;
    }
protected:
    ~RadioPort() {}
};

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_PORTS_H
