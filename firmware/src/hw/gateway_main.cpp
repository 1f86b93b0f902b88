// gateway_main.cpp: the gateway's Arduino entry points and its thin hardware layer:
// Clock over millis()/micros(), SerialPort over the USART0 driver of uart.cpp (not the core's
// HardwareSerial: see uart.h), RadioPort over the lean nRF24 driver (nrf24_lean.h) or, built with
// -DDAFTC_RADIO_RF24 (`make gateway_rf24`), over RF24: the reference the lean driver is measured
// against (firmware/README.md "RF24 vs the lean driver").
// All the logic is in src/logic/gateway.cpp.
#include <Arduino.h>
#ifdef DAFTC_RADIO_RF24
#include <RF24.h>
#else
#include "nrf24_lean.h"
#endif

#include "boot.h"
#include "gateway.h"
#include "pins.h"
#include "radio_timing.h"
#include "uart.h"

using daftc::fw::Clock;
using daftc::fw::IdleHook;
using daftc::fw::PacketSink;
using daftc::fw::RadioPort;
using daftc::fw::RadioResult;
using daftc::fw::RadioSettings;
using daftc::fw::SerialPort;

static_assert(F_CPU % (8UL * DAFTC_SERIAL_BAUD) == 0, "the baud rate must be exact (U2X)");

namespace {

class ArduinoClock : public Clock {
public:
    uint32_t micros() override { return ::micros(); }
    uint32_t millis() override { return ::millis(); }
};

class UsbSerial : public SerialPort {
public:
    int16_t read() override { return daftc::fw::uart::read(); }
    size_t write(const uint8_t* data, size_t len) override {
        return daftc::fw::uart::write(data, len);
    }
    uint16_t take_overruns() override { return daftc::fw::uart::take_overruns(); }
    uint8_t peek(const uint8_t** run) override { return daftc::fw::uart::peek(run); }
    void consume(uint8_t k) override { daftc::fw::uart::consume(k); }
    uint16_t tx_free() override { return daftc::fw::uart::tx_free(); }
};

#ifdef DAFTC_RADIO_RF24
rf24_datarate_e rf24_rate(uint8_t data_rate) {
    switch (data_rate) {
        case daftc::DATA_RATE_RATE_1MBPS: return RF24_1MBPS;
        case daftc::DATA_RATE_RATE_250KBPS: return RF24_250KBPS;
        default: return RF24_2MBPS;
    }
}

class Rf24Port : public RadioPort {
public:
    explicit Rf24Port(RF24& radio) : radio_(radio), up_(false) {}

    bool configure(const RadioSettings& s) override {
        if (!up_) up_ = radio_.begin();
        if (!up_ || !radio_.isChipConnected()) {
            up_ = false;
            return false;
        }
        radio_.setAddressWidth(daftc::fw::RADIO_ADDRESS_BYTES);
        radio_.setChannel(s.channel);
        if (!radio_.setDataRate(rf24_rate(s.data_rate))) {
            up_ = false;
            return false;
        }
        radio_.setCRCLength(RF24_CRC_16);
        radio_.setAutoAck(true);
        radio_.enableDynamicPayloads();
        radio_.enableAckPayload();
        radio_.enableDynamicAck();  // v2: GROUP broadcasts go without ACK
        radio_.setRetries(s.retry_delay, s.retries);
        radio_.stopListening();
        radio_.flush_rx();
        radio_.flush_tx();
        radio_.clearStatusFlags();
        return true;
    }

    void transact(const uint8_t* address, const uint8_t* body, uint8_t len, uint32_t timeout_us,
                  const IdleHook* idle, RadioResult* out) override {
        out->ack_len = 0u;
        out->arc = 0u;
        out->rpd = 0u;
        if (!up_) {
            out->acked = false;
            out->timed_out = true;
            return;
        }
        radio_.openWritingPipe(address);
        radio_.clearStatusFlags();
        radio_.startFastWrite(body, len, false, true);  // CE stays high until we are done
        const uint32_t t0 = ::micros();
        uint8_t st = 0u;
        for (;;) {
            st = radio_.update();
            if ((st & (RF24_TX_DS | RF24_TX_DF)) != 0u) break;
            if (static_cast<uint32_t>(::micros() - t0) > timeout_us) break;
            if (idle != nullptr) (*idle)();
        }
        radio_.ce(LOW);
        out->acked = (st & RF24_TX_DS) != 0u;
        out->timed_out = (st & (RF24_TX_DS | RF24_TX_DF)) == 0u;
        out->arc = radio_.getARC();
        out->rpd = radio_.testRPD() ? 1u : 0u;
        if (!out->acked) radio_.flush_tx();  // MAX_RT leaves the payload in the TX FIFO
        if (out->acked && radio_.available()) {
            const uint8_t n = radio_.getDynamicPayloadSize();  // 0 (and flushed) if corrupt
            if (n > 0u && n <= sizeof out->ack) {
                radio_.read(out->ack, n);
                out->ack_len = n;
            }
        }
        if (radio_.available()) radio_.flush_rx();
        radio_.clearStatusFlags();
    }

    // ---- radio schedule v2 over RF24 (the reference; a lean driver would cut the SPI time) ----
    bool broadcast(const uint8_t* address, const uint8_t* const* bodies, const uint8_t* lens,
                   uint8_t n, const IdleHook* idle) override {
        (void)idle;
        if (!up_) return false;
        radio_.txStandBy();  // the previous broadcast has left the FIFO (no-ACK: never MAX_RT)
        radio_.openWritingPipe(address);
        bool ok = true;
        for (uint8_t k = 0; k < n; ++k) {
            // multicast = W_TX_PAYLOAD_NOACK; CE stays high, the FIFO streams on its own
            if (!radio_.writeFast(bodies[k], lens[k], true)) ok = false;
        }
        return ok;
    }

    void listen(const uint8_t* address, uint32_t until_us, const IdleHook* idle,
                const PacketSink* sink) override {
        if (!up_) return;
        radio_.txStandBy();
        radio_.openReadingPipe(1, address);
        radio_.startListening();
        uint8_t body[daftc::RADIO_MAX_PAYLOAD];
        for (;;) {
            uint8_t pipe = 0u;
            if ((sink->ready == nullptr || sink->ready(sink->ctx)) && radio_.available(&pipe)) {
                const uint8_t n = radio_.getDynamicPayloadSize();  // 0 (and flushed) if corrupt
                if (n > 0u && n <= sizeof body) {
                    radio_.read(body, n);
                    sink->fn(sink->ctx, body, n, ::micros());
                }
                // the serial line and `done` after every packet too: a sink slower than the
                // packets (its serial frame waiting for the TX ring) must not starve the idle
                // hook, which is where the host's next FIRST batch is seen (it ends the window)
                if (idle != nullptr) (*idle)();
                if (sink->done != nullptr && sink->done(sink->ctx)) break;
                continue;
            }
            if (static_cast<int32_t>(::micros() - until_us) >= 0) break;
            if (idle != nullptr) (*idle)();
            if (sink->done != nullptr && sink->done(sink->ctx)) break;
        }
        radio_.stopListening();
        radio_.flush_rx();
        radio_.clearStatusFlags();
    }

private:
    RF24& radio_;
    bool up_;
};

RF24 g_radio(PIN_RADIO_CE, PIN_RADIO_CSN);
ArduinoClock g_clock;
UsbSerial g_serial;
Rf24Port g_port(g_radio);
#else  // the lean driver

namespace nrf = daftc::fw::nrf24;

bool same5(const uint8_t* a, const uint8_t* b) {
    for (uint8_t i = 0; i < 5u; ++i) {
        if (a[i] != b[i]) return false;
    }
    return true;
}

void copy5(uint8_t* dst, const uint8_t* src) {
    for (uint8_t i = 0; i < 5u; ++i) dst[i] = src[i];
}

// RadioPort over nrf24_lean.h: one CSN window per command, STATUS from each command's first
// byte, polled (no IRQ).  The radio is a PTX between calls; listen() makes it a PRX for the v2
// telemetry window and back.  Addresses are cached: a register is written only when it changes.
class LeanPort : public RadioPort {
public:
    LeanPort() : up_(false), begun_(false), ce_(false), tx_valid_(false), p1_valid_(false) {}

    bool configure(const RadioSettings& s) override {
        if (!begun_) {
            nrf::begin();
            delay(5);  // power-on reset (datasheet: 10.3 ms worst case from VDD; setup() is later)
            begun_ = true;
        }
        ce_off();
        up_ = false;
        tx_valid_ = false;
        p1_valid_ = false;
        nrf::write_reg(nrf::REG_CONFIG, 0u);  // power down while the registers change
        nrf::write_reg(nrf::REG_SETUP_AW, 3u);  // 5-byte addresses
        if (nrf::read_reg(nrf::REG_SETUP_AW) != 3u) return false;  // nothing on the bus
        uint8_t rf = nrf::RF_PWR_0DBM;
        if (s.data_rate == daftc::DATA_RATE_RATE_250KBPS) {
            rf |= nrf::RF_DR_LOW;
        } else if (s.data_rate != daftc::DATA_RATE_RATE_1MBPS) {
            rf |= nrf::RF_DR_HIGH;
        }
        nrf::write_reg(nrf::REG_RF_SETUP, rf);
        if (nrf::read_reg(nrf::REG_RF_SETUP) != rf) return false;  // (a non-+ part: no 250 kbps)
        nrf::write_reg(nrf::REG_RF_CH, static_cast<uint8_t>(s.channel & 0x7Fu));
        nrf::write_reg(nrf::REG_SETUP_RETR, static_cast<uint8_t>(((s.retry_delay & 0x0Fu) << 4) |
                                                                 (s.retries & 0x0Fu)));
        const uint8_t feat = nrf::FEATURE_EN_DPL | nrf::FEATURE_EN_ACK_PAY | nrf::FEATURE_EN_DYN_ACK;
        nrf::write_reg(nrf::REG_FEATURE, feat);
        if (nrf::read_reg(nrf::REG_FEATURE) != feat) {  // an nRF24L01 (non-+): ACTIVATE first
            const uint8_t key = 0x73u;
            nrf::write_buf(nrf::CMD_ACTIVATE, &key, 1u);
            nrf::write_reg(nrf::REG_FEATURE, feat);
        }
        nrf::write_reg(nrf::REG_DYNPD, 0x3Fu);
        nrf::write_reg(nrf::REG_EN_AA, 0x3Fu);
        nrf::write_reg(nrf::REG_EN_RXADDR, 0x03u);  // pipe 0 (ACKs), pipe 1 (v2 window)
        nrf::write_reg(nrf::REG_CONFIG, CONFIG_TX);
        delay(5);  // power down -> standby-I (Tpd2stby: 1.5 ms, 4.5 ms with a slow crystal)
        nrf::command(nrf::CMD_FLUSH_RX);
        nrf::command(nrf::CMD_FLUSH_TX);
        nrf::write_reg(nrf::REG_STATUS, nrf::ST_FLAGS);
        up_ = true;
        return true;
    }

    void transact(const uint8_t* address, const uint8_t* body, uint8_t len, uint32_t timeout_us,
                  const IdleHook* idle, RadioResult* out) override {
        out->ack_len = 0u;
        out->arc = 0u;
        out->rpd = 0u;
        out->acked = false;
        out->timed_out = true;
        if (!up_) return;
        tx_drain();
        ce_off();
        set_tx(address);
        nrf::write_reg(nrf::REG_STATUS, nrf::ST_FLAGS);
        nrf::write_buf(nrf::CMD_W_TX_PAYLOAD, body, len);
        ce_on();  // the transmission starts 130 us later (TX settling)
        const uint32_t t0 = ::micros();
        uint8_t st = 0u;
        for (;;) {
            st = nrf::status();
            if ((st & (nrf::ST_TX_DS | nrf::ST_MAX_RT)) != 0u) break;
            if (static_cast<uint32_t>(::micros() - t0) > timeout_us) break;
            if (idle != nullptr) (*idle)();
        }
        ce_off();
        out->acked = (st & nrf::ST_TX_DS) != 0u;
        out->timed_out = (st & (nrf::ST_TX_DS | nrf::ST_MAX_RT)) == 0u;
        out->arc = static_cast<uint8_t>(nrf::read_reg(nrf::REG_OBSERVE_TX) & 0x0Fu);
        out->rpd = static_cast<uint8_t>(nrf::read_reg(nrf::REG_RPD) & 0x01u);
        if (!out->acked) nrf::command(nrf::CMD_FLUSH_TX);  // MAX_RT keeps the payload queued
        st = nrf::status();
        if (out->acked && nrf::rx_ready(st)) {
            out->ack_len = nrf::read_payload(out->ack, sizeof out->ack);  // 0 if corrupt
            st = nrf::status();
        }
        if (nrf::rx_ready(st)) nrf::command(nrf::CMD_FLUSH_RX);
        nrf::write_reg(nrf::REG_STATUS, nrf::ST_FLAGS);
    }

    bool broadcast(const uint8_t* address, const uint8_t* const* bodies, const uint8_t* lens,
                   uint8_t n, const IdleHook* idle) override {
        (void)idle;
        if (!up_ || n > 3u) return false;
        if (!tx_valid_ || !same5(address, tx_addr_)) {
            tx_drain();  // another address: the previous broadcast leaves the FIFO first
            ce_off();
            set_tx(address);
        }
        nrf::write_reg(nrf::REG_STATUS, nrf::ST_FLAGS);
        // Same address: each packet queues behind the previous broadcast's (the TX FIFO holds 3
        // and streams with CE high), waiting only for a free FIFO entry, not for an empty FIFO:
        // the gateway decodes the host's next batch while these are on air (a batch's air time,
        // ~460 us, is under the host's batch period, ~690 us)
        const uint32_t t0 = ::micros();
        for (uint8_t k = 0; k < n; ++k) {
            while ((nrf::status() & nrf::ST_TX_FULL) != 0u) {
                if (static_cast<uint32_t>(::micros() - t0) > 2000u) {  // bounded (tx_drain's)
                    nrf::command(nrf::CMD_FLUSH_TX);
                    break;
                }
            }
            nrf::write_buf(nrf::CMD_W_TX_PAYLOAD_NOACK, bodies[k], lens[k]);
        }
        // CE stays high: the FIFO streams on its own, one TX settling for the lot, and the air
        // time overlaps the gateway's next work
        if (!ce_) ce_on();
        return true;
    }

    void listen(const uint8_t* address, uint32_t until_us, const IdleHook* idle,
                const PacketSink* sink) override {
        if (!up_) return;
        tx_drain();
        ce_off();
        if (!p1_valid_ || !same5(address, p1_addr_)) {
            nrf::write_buf(nrf::CMD_W_REGISTER | nrf::REG_RX_ADDR_P1, address, 5u);
            copy5(p1_addr_, address);
            p1_valid_ = true;
        }
        nrf::write_reg(nrf::REG_CONFIG, CONFIG_TX | nrf::CONFIG_PRIM_RX);
        nrf::command(nrf::CMD_FLUSH_RX);
        nrf::write_reg(nrf::REG_STATUS, nrf::ST_FLAGS);
        ce_on();  // RX settling: 130 us
        uint8_t body[daftc::RADIO_MAX_PAYLOAD];
        for (;;) {
            if ((sink->ready == nullptr || sink->ready(sink->ctx)) && nrf::rx_ready(nrf::status())) {
                const uint8_t n = nrf::read_payload(body, sizeof body);  // 0 (and flushed) if corrupt
                if (n > 0u) sink->fn(sink->ctx, body, n, ::micros());
                // after every packet too (see the RF24 port above): never starve the idle hook
                if (idle != nullptr) (*idle)();
                if (sink->done != nullptr && sink->done(sink->ctx)) break;
                continue;
            }
            if (static_cast<int32_t>(::micros() - until_us) >= 0) break;
            if (idle != nullptr) (*idle)();
            if (sink->done != nullptr && sink->done(sink->ctx)) break;
        }
        ce_off();
        nrf::write_reg(nrf::REG_CONFIG, CONFIG_TX);
        nrf::command(nrf::CMD_FLUSH_RX);
        nrf::write_reg(nrf::REG_STATUS, nrf::ST_FLAGS);
    }

private:
    static constexpr uint8_t CONFIG_TX = nrf::CONFIG_EN_CRC | nrf::CONFIG_CRCO | nrf::CONFIG_PWR_UP;
    // A broadcast's packets are still in the TX FIFO: wait for them (<= 3 packets + settling,
    // ~640 us at 2 Mbps; 2 ms bound, then flush).
    void tx_drain() {
        if (!ce_) return;  // CE low: nothing is being sent
        const uint32_t t0 = ::micros();
        while ((nrf::read_reg(nrf::REG_FIFO_STATUS) & nrf::FIFO_TX_EMPTY) == 0u) {
            if (static_cast<uint32_t>(::micros() - t0) > 2000u) {
                nrf::command(nrf::CMD_FLUSH_TX);
                break;
            }
        }
    }
    void set_tx(const uint8_t* address) {
        if (tx_valid_ && same5(address, tx_addr_)) return;
        nrf::write_buf(nrf::CMD_W_REGISTER | nrf::REG_TX_ADDR, address, 5u);
        nrf::write_buf(nrf::CMD_W_REGISTER | nrf::REG_RX_ADDR_P0, address, 5u);  // for the ACK
        copy5(tx_addr_, address);
        tx_valid_ = true;
    }
    void ce_on() {
        nrf::ce_high();
        ce_ = true;
    }
    void ce_off() {
        nrf::ce_low();
        ce_ = false;
    }

    uint8_t tx_addr_[5];
    uint8_t p1_addr_[5];
    bool up_;
    bool begun_;
    bool ce_;
    bool tx_valid_;
    bool p1_valid_;
};

ArduinoClock g_clock;
UsbSerial g_serial;
LeanPort g_port;
#endif
daftc::fw::Gateway g_gateway(g_clock, g_serial, g_port);

}  // namespace

void setup() {
    daftc::fw::uart::begin(DAFTC_SERIAL_BAUD);  // 1 Mbaud: U2X, UBRR0 = 1, exact at 16 MHz
    g_gateway.begin();
    daftc::fw::watchdog_start();
}

void loop() {
    if (!daftc::fw::stack_canary_ok()) {
        for (;;) {
        }  // the stack reached static RAM: stop and let the watchdog reset the board
    }
    daftc::fw::watchdog_kick();
    g_gateway.poll();
}
