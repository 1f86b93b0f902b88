// radio_timing.cpp: see radio_timing.h.
#include "radio_timing.h"

#include "daftc_protocol.h"

namespace daftc {
namespace fw {

static uint32_t bit_time_x2(uint8_t data_rate) {  // half-microseconds per bit
    switch (data_rate) {
        case DATA_RATE_RATE_2MBPS: return 1u;
        case DATA_RATE_RATE_1MBPS: return 2u;
        default: return 8u;  // 250 kbps
    }
}

uint32_t radio_air_us(uint8_t data_rate, uint8_t payload) {
    const uint32_t bits = 8u * (1u + RADIO_ADDRESS_BYTES + payload + 2u) + 9u;
    return (bits * bit_time_x2(data_rate) + 1u) / 2u;
}

uint8_t radio_min_retry_delay(uint8_t data_rate, uint8_t ack_len) {
    if (data_rate == DATA_RATE_RATE_250KBPS) return ack_len == 0u ? 1u : 5u;
    if (data_rate == DATA_RATE_RATE_2MBPS && ack_len <= 15u) return 0u;
    if (data_rate == DATA_RATE_RATE_1MBPS && ack_len <= 5u) return 0u;
    return 1u;
}

uint32_t radio_ok_us(uint8_t data_rate, uint8_t tx_len, uint8_t ack_len) {
    return RADIO_SPI_OVERHEAD_US + RADIO_SETTLE_US + radio_air_us(data_rate, tx_len) +
           RADIO_SETTLE_US + radio_air_us(data_rate, ack_len);
}

uint32_t radio_worst_us(uint8_t data_rate, uint8_t retry_delay, uint8_t retries, uint8_t tx_len,
                        uint8_t ack_len) {
    const uint32_t ard = (static_cast<uint32_t>(retry_delay) + 1u) * 250u;
    const uint32_t ack = RADIO_SETTLE_US + radio_air_us(data_rate, ack_len);
    const uint32_t wait = ard > ack ? ard : ack;  // an attempt waits ARD, or sees the ACK
    const uint32_t attempt = RADIO_SETTLE_US + radio_air_us(data_rate, tx_len) + wait;
    return RADIO_SPI_OVERHEAD_US + (static_cast<uint32_t>(retries) + 1u) * attempt;
}

uint8_t radio_clamp_retries(uint8_t data_rate, uint8_t retry_delay, uint8_t wanted,
                            uint8_t n_robots, uint8_t tx_len, uint8_t ack_len,
                            uint32_t budget_us) {
    if (n_robots == 0u) return wanted;
    uint8_t r = wanted;
    while (r > 0u) {
        const uint32_t t = radio_worst_us(data_rate, retry_delay, r, tx_len, ack_len);
        if (t * n_robots <= budget_us) break;
        --r;
    }
    return r;
}

}  // namespace fw
}  // namespace daftc
