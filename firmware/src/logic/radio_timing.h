// radio_timing.h: the nRF24L01 transaction time model the gateway schedules with.
//
// One transaction = the gateway's SPI work + TX settling + (ARC + 1) attempts.  An attempt is the
// packet on air plus either the ACK (RX turnaround + ACK packet with payload) or, when it fails,
// the auto-retransmit delay ARD.  Times in microseconds, from the nRF24L01+ datasheet:
//   packet bits = 8 * (1 preamble + 5 address + payload + 2 CRC) + 9 packet-control bits
//   settling 130 us (TX and RX), ARD = (retry_delay + 1) * 250 us.
// SPI_OVERHEAD_US bounds the gateway's SPI work per transaction (address, payload, status polls,
// ARC, RPD, ACK payload read, flag clears), from the cycle analysis in firmware/README.md.
#ifndef DAFTC_FW_RADIO_TIMING_H
#define DAFTC_FW_RADIO_TIMING_H

#include <stdint.h>

namespace daftc {
namespace fw {

constexpr uint16_t RADIO_SETTLE_US = 130u;
constexpr uint16_t RADIO_SPI_OVERHEAD_US = 300u;
constexpr uint8_t RADIO_ADDRESS_BYTES = 5u;

// Air time of one packet with `payload` bytes at data_rate (DATA_RATE_* of the protocol).
uint32_t radio_air_us(uint8_t data_rate, uint8_t payload);
// The smallest retry_delay (ARD index) that leaves room for an ACK carrying ack_len bytes
// (datasheet: 500 us covers any ACK payload at 1 and 2 Mbps, 1500 us at 250 kbps).
uint8_t radio_min_retry_delay(uint8_t data_rate, uint8_t ack_len);
// Time of a transaction acknowledged on the first attempt.
uint32_t radio_ok_us(uint8_t data_rate, uint8_t tx_len, uint8_t ack_len);
// Upper bound of a transaction with `retries` retransmissions that all fail (or succeed last).
uint32_t radio_worst_us(uint8_t data_rate, uint8_t retry_delay, uint8_t retries, uint8_t tx_len,
                        uint8_t ack_len);
// The most retries (<= wanted) for which n_robots worst-case transactions fit in budget_us;
// 0 when even single attempts do not fit (the schedule's deadline check then takes over).
uint8_t radio_clamp_retries(uint8_t data_rate, uint8_t retry_delay, uint8_t wanted,
                            uint8_t n_robots, uint8_t tx_len, uint8_t ack_len,
                            uint32_t budget_us);

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_RADIO_TIMING_H
