// test_safety.cpp: the robot's failsafe state machine (logic/safety.*).
#include "check.h"
#include "daftc_protocol.h"
#include "safety.h"
#include "seq.h"

using namespace daftc;
using namespace daftc::fw;

static const uint8_t EN = COMMAND_FLAG_ENABLE;

TEST(seq_newer_rule) {
    CHECK(seq_newer(1, 0));
    CHECK(seq_newer(32767, 0));
    CHECK(!seq_newer(32768, 0));
    CHECK(!seq_newer(5, 5));
    CHECK(!seq_newer(4, 5));
    CHECK(seq_newer(0, 65535));  // wrap
    CHECK(seq_newer(10, 65530));
    CHECK(!seq_newer(65530, 10));
}

TEST(safety_boots_latched_and_off) {
    Safety s;
    s.init(100, 0);
    s.update(0);
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) != 0);
    CHECK_EQ(s.duty_left(), 0);
}

TEST(safety_enabled_command_runs_motors) {
    Safety s;
    s.init(100, 0);
    CHECK_EQ(s.on_command(1, 100, -50, EN, 200, 10), VERDICT_APPLIED);
    CHECK(s.motors_enabled());
    CHECK_EQ(s.duty_left(), 100);
    CHECK_EQ(s.duty_right(), -50);
    CHECK_EQ(s.last_seq(), 1);
    CHECK((s.status() & TELEMETRY_STATUS_MOTORS_ENABLED) != 0);
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) == 0);
}

TEST(safety_stale_seq_ignored_and_refreshes_nothing) {
    Safety s;
    s.init(100, 0);
    s.on_command(10, 100, 100, EN, 1000, 0);
    CHECK_EQ(s.on_command(10, 200, 200, EN, 1000, 50), VERDICT_STALE_SEQ);
    CHECK_EQ(s.on_command(9, 200, 200, EN, 1000, 60), VERDICT_STALE_SEQ);
    CHECK_EQ(s.duty_left(), 100);
    s.update(99);
    CHECK(s.motors_enabled());
    s.update(100);  // 100 ms after the last *applied* command: the repeats did not refresh it
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) != 0);
}

TEST(safety_timeout_latches_until_enabled_command) {
    Safety s;
    s.init(100, 0);
    s.on_command(1, 50, 50, EN, 1000, 0);
    s.update(150);
    CHECK(!s.motors_enabled());
    // a newer command without ENABLE: accepted, motors stay off, latch stays
    CHECK_EQ(s.on_command(2, 50, 50, 0, 1000, 160), VERDICT_APPLIED);
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) != 0);
    // an enabled command clears it
    s.on_command(3, 60, 60, EN, 1000, 170);
    CHECK(s.motors_enabled());
    CHECK_EQ(s.duty_left(), 60);
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) == 0);
}

TEST(safety_timeout_is_configurable) {
    Safety s;
    s.init(250, 0);
    s.on_command(1, 50, 50, EN, 1000, 0);
    s.update(249);
    CHECK(s.motors_enabled());
    s.update(250);
    CHECK(!s.motors_enabled());
}

TEST(safety_command_without_enable_stops) {
    Safety s;
    s.init(100, 0);
    s.on_command(1, 50, 50, EN, 1000, 0);
    s.on_command(2, 50, 50, 0, 1000, 10);
    CHECK(!s.motors_enabled());
    CHECK_EQ(s.duty_left(), 0);
    s.on_command(3, 70, 70, EN, 1000, 20);
    CHECK(s.motors_enabled());
}

TEST(safety_expiry_stops_without_latch) {
    Safety s;
    s.init(100, 0);
    s.on_command(1, 50, 50, EN, 30, 0);
    s.update(29);
    CHECK(s.motors_enabled());
    s.update(30);
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_COMMAND_EXPIRED) != 0);
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) == 0);
    s.on_command(2, 50, 50, EN, 30, 40);  // a newer command resumes
    CHECK(s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_COMMAND_EXPIRED) == 0);
}

TEST(safety_estop_latches_until_enabled_newer_command) {
    Safety s;
    s.init(100, 0);
    s.on_command(1, 50, 50, EN, 1000, 0);
    s.on_estop(5);
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_ESTOP_LATCHED) != 0);
    CHECK_EQ(s.on_command(1, 50, 50, EN, 1000, 6), VERDICT_STALE_SEQ);  // same seq: stays off
    CHECK(!s.motors_enabled());
    s.on_command(2, 50, 50, 0, 1000, 7);  // newer, not enabled: stays latched
    CHECK((s.status() & TELEMETRY_STATUS_ESTOP_LATCHED) != 0);
    s.on_command(3, 50, 50, EN, 1000, 8);
    CHECK(s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_ESTOP_LATCHED) == 0);
}

TEST(safety_estop_flag_in_command) {
    Safety s;
    s.init(100, 0);
    s.on_command(1, 50, 50, EN, 1000, 0);
    s.on_command(2, 50, 50, EN | COMMAND_FLAG_ESTOP, 1000, 1);
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_ESTOP_LATCHED) != 0);
}

TEST(safety_reports_reset_cause) {
    Safety s;
    s.init(100, TELEMETRY_STATUS_WATCHDOG_RESET | TELEMETRY_STATUS_BROWNOUT_RESET | 0x80);
    CHECK((s.status() & TELEMETRY_STATUS_WATCHDOG_RESET) != 0);
    CHECK((s.status() & TELEMETRY_STATUS_BROWNOUT_RESET) != 0);
    CHECK((s.status() & 0x80) == 0);
}

TEST(safety_millis_wrap) {
    Safety s;
    s.init(100, 0);
    const uint32_t t0 = 0xFFFFFFF0u;
    s.on_command(1, 50, 50, EN, 1000, t0);
    s.update(t0 + 50u);  // wraps through 0
    CHECK(s.motors_enabled());
    s.update(t0 + 100u);
    CHECK(!s.motors_enabled());
}

TEST(safety_stop_due_is_the_earlier_of_failsafe_and_expiry) {
    Safety s;
    s.init(100, 0);
    CHECK_EQ(s.on_command(1, 100, 100, EN, 30, 1000), VERDICT_APPLIED);
    CHECK_EQ(s.stop_due_ms(), 1030u);  // expiry first
    s.update(1029);
    CHECK(s.motors_enabled());
    s.update(1030);
    CHECK(!s.motors_enabled());
    CHECK_EQ(s.on_command(2, 100, 100, EN, 500, 2000), VERDICT_APPLIED);
    CHECK_EQ(s.stop_due_ms(), 2100u);  // failsafe first
    CHECK_EQ(s.on_command(2, 100, 100, EN, 500, 2050), VERDICT_STALE_SEQ);
    CHECK_EQ(s.stop_due_ms(), 2100u);  // a stale seq refreshes nothing
    s.update(2099);
    CHECK(s.motors_enabled());
    s.update(2100);
    CHECK(!s.motors_enabled());
    CHECK((s.status() & TELEMETRY_STATUS_FAILSAFE) != 0);
    // across the millis() wrap
    CHECK_EQ(s.on_command(3, 1, 1, EN, 200, 0xFFFFFFF0u), VERDICT_APPLIED);
    CHECK_EQ(s.stop_due_ms(), static_cast<uint32_t>(0xFFFFFFF0u + 100u));
}
