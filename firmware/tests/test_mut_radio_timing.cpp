// test_mut_radio_timing.cpp: the radio timing rules bench/mutation_firmware.py found unpinned
// (logic/radio_timing.cpp): the ARD table's boundaries per data rate (the smallest retry delay
// that leaves room for an ACK payload of ack_len bytes) and radio_clamp_retries' edges (one robot
// is clamped too; a budget exactly the worst case fits).
#include "check.h"
#include "daftc_protocol.h"
#include "radio_timing.h"

using namespace daftc;
using namespace daftc::fw;

TEST(mut_radio_min_retry_delay_table_boundaries) {
    // 250 kbps: 500 us (ARD 1) only without an ACK payload, else 1500 us (ARD 5)
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_250KBPS, 0), 1);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_250KBPS, 1), 5);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_250KBPS, 32), 5);
    // 2 Mbps: 250 us (ARD 0) up to 15 payload bytes, 500 us from 16
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_2MBPS, 0), 0);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_2MBPS, 15), 0);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_2MBPS, 16), 1);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_2MBPS, 32), 1);
    // 1 Mbps: 250 us up to 5 payload bytes, 500 us from 6
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_1MBPS, 0), 0);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_1MBPS, 5), 0);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_1MBPS, 6), 1);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_1MBPS, 32), 1);
}

TEST(mut_radio_clamp_retries_one_robot_and_an_exact_budget) {
    const uint8_t rate = DATA_RATE_RATE_2MBPS;
    const uint32_t worst3 = radio_worst_us(rate, 1, 3, 10, 32);
    const uint32_t worst2 = radio_worst_us(rate, 1, 2, 10, 32);
    CHECK(worst2 < worst3);
    // one robot is scheduled like any other: a budget short of 3 retries clamps it to 2
    CHECK_EQ(radio_clamp_retries(rate, 1, 3, 1, 10, 32, worst3 - 1), 2);
    // a budget of exactly n worst cases fits them
    CHECK_EQ(radio_clamp_retries(rate, 1, 3, 1, 10, 32, worst3), 3);
    CHECK_EQ(radio_clamp_retries(rate, 1, 3, 4, 10, 32, 4 * worst3), 3);
    CHECK_EQ(radio_clamp_retries(rate, 1, 3, 4, 10, 32, 4 * worst3 - 1), 2);
    // no robot: nothing to fit, the wanted count stands
    CHECK_EQ(radio_clamp_retries(rate, 1, 3, 0, 10, 32, 0), 3);
}
