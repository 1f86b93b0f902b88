// test_robot.cpp: robot logic (logic/robot.*), pin-level conversions (logic/robot_io.h) and the
// radio timing model (logic/radio_timing.*).
#include "check.h"
#include "daftc_protocol.h"
#include "radio_timing.h"
#include "robot.h"
#include "robot_io.h"

using namespace daftc;
using namespace daftc::fw;

static uint8_t command_body(uint16_t seq, int16_t dl, int16_t dr, uint8_t flags, uint16_t expiry,
                            uint8_t* out) {
    Command c;
    c.robot = 0;
    c.seq = seq;
    c.duty_left = dl;
    c.duty_right = dr;
    c.flags = flags;
    c.expiry_ms = expiry;
    size_t n = 0;
    if (command_radio_encode(c, out, RADIO_MAX_BODY, &n) != STATUS_OK) return 0;
    return static_cast<uint8_t>(n);
}

static Sensors sample() {
    Sensors s = Sensors();
    s.accel[0] = -3;
    s.accel[1] = 4;
    s.accel[2] = 16384;
    s.gyro[0] = 7;
    s.gyro[1] = -8;
    s.gyro[2] = 131;
    s.imu_ok = true;
    s.encoder_left = -32768;
    s.encoder_right = 32767;
    s.battery = 148;
    return s;
}

TEST(robot_first_ack_is_ready_then_telemetry) {
    Robot r;
    r.init(7, TELEMETRY_STATUS_WATCHDOG_RESET, 100, CAPABILITIES_RADIO | CAPABILITIES_MOTORS);
    uint8_t ack[32];
    uint8_t n = r.build_ack(sample(), ack, sizeof ack);
    CHECK_EQ(n, READY_RADIO_BODY_SIZE);
    Ready ready;
    CHECK_EQ(ready_radio_decode(ack, n, &ready), STATUS_OK);
    CHECK_EQ(ready.role, ROLE_ROBOT);
    CHECK_EQ(ready.schema_hash, SCHEMA_HASH);
    CHECK_EQ(ready.protocol_version, PROTOCOL_VERSION);
    CHECK_EQ(ready.capabilities, CAPABILITIES_RADIO | CAPABILITIES_MOTORS);
    uint8_t body[24];
    const uint8_t bl = command_body(5, 10, 20, COMMAND_FLAG_ENABLE, 100, body);
    CHECK_EQ(r.on_radio(body, bl, 3), RX_COMMAND_APPLIED);
    Sensors later = sample();
    later.sample_ms = 0x12345;  // the IMU sample's time, mod 2^16
    n = r.build_ack(later, ack, sizeof ack);
    CHECK_EQ(n, TELEMETRY_RADIO_BODY_SIZE);
    Telemetry t;
    t.robot = 99;
    CHECK_EQ(telemetry_radio_decode(ack, n, &t), STATUS_OK);
    CHECK_EQ(t.robot, 99);  // untouched: the radio body has no robot field
    CHECK_EQ(t.seq, 0);
    CHECK_EQ(t.timestamp_ms, 0x2345);
    CHECK_EQ(t.last_command_seq, 5);
    CHECK_EQ(t.accel_z, 16384);
    CHECK_EQ(t.gyro_y, -8);
    CHECK_EQ(t.encoder_left, -32768);
    CHECK_EQ(t.encoder_right, 32767);
    CHECK_EQ(t.battery, 148);
    CHECK((t.status & TELEMETRY_STATUS_MOTORS_ENABLED) != 0);
    CHECK((t.status & TELEMETRY_STATUS_WATCHDOG_RESET) != 0);
    CHECK((t.status & TELEMETRY_STATUS_IMU_ERROR) == 0);
    n = r.build_ack(sample(), ack, sizeof ack);
    CHECK_EQ(telemetry_radio_decode(ack, n, &t), STATUS_OK);
    CHECK_EQ(t.seq, 1);  // telemetry seq counts samples
}

TEST(robot_imu_error_flag) {
    Robot r;
    r.init(1, 0, 100, 0);
    uint8_t body[24];
    r.on_radio(body, command_body(1, 0, 0, 0, 100, body), 0);
    Sensors s = sample();
    s.imu_ok = false;
    uint8_t ack[32];
    const uint8_t n = r.build_ack(s, ack, sizeof ack);
    Telemetry t;
    CHECK_EQ(telemetry_radio_decode(ack, n, &t), STATUS_OK);
    CHECK((t.status & TELEMETRY_STATUS_IMU_ERROR) != 0);
}

TEST(robot_rejects_bad_bodies_and_counts_them) {
    Robot r;
    r.init(1, 0, 100, 0);
    uint8_t body[32];
    const uint8_t n = command_body(1, 10, 10, COMMAND_FLAG_ENABLE, 100, body);
    CHECK_EQ(r.on_radio(body, 0, 0), RX_BAD);
    CHECK_EQ(r.on_radio(body, static_cast<uint8_t>(n - 1), 0), RX_BAD);  // short
    uint8_t junk[3] = {0x55, 1, 2};
    CHECK_EQ(r.on_radio(junk, 3, 0), RX_BAD);  // unknown id
    body[3] = 0x00;  // duty_left = 0x??00 -> make it out of range
    body[4] = 0x40;
    CHECK_EQ(r.on_radio(body, n, 0), RX_BAD);
    CHECK(!r.safety().motors_enabled());
    CHECK_EQ(r.counters().bad, 4);
    uint8_t tel[32];
    const uint8_t tn = r.build_ack(sample(), tel, sizeof tel);
    CHECK_EQ(r.on_radio(tel, tn, 0), RX_BAD);  // a robot never receives READY/TELEMETRY
}

TEST(robot_estop_body_latches) {
    Robot r;
    r.init(1, 0, 100, 0);
    uint8_t body[24];
    r.on_radio(body, command_body(1, 10, 10, COMMAND_FLAG_ENABLE, 100, body), 0);
    CHECK(r.safety().motors_enabled());
    Estop e;
    e.reason = 2;
    size_t n = 0;
    CHECK_EQ(estop_radio_encode(e, body, sizeof body, &n), STATUS_OK);
    CHECK_EQ(r.on_radio(body, static_cast<uint8_t>(n), 1), RX_ESTOP);
    CHECK(!r.safety().motors_enabled());
    CHECK((r.safety().status() & TELEMETRY_STATUS_ESTOP_LATCHED) != 0);
}

TEST(motor_drive_sign_is_direction) {
    MotorDrive d = motor_drive(200);
    CHECK_EQ(d.pwm, 200);
    CHECK(d.in1 && !d.in2);
    d = motor_drive(-255);
    CHECK_EQ(d.pwm, 255);
    CHECK(!d.in1 && d.in2);
    d = motor_drive(0);
    CHECK_EQ(d.pwm, 0);
    CHECK(!d.in1 && !d.in2);
    d = motor_drive(1000);  // clamped
    CHECK_EQ(d.pwm, 255);
    d = motor_drive(-1000);
    CHECK_EQ(d.pwm, 255);
    CHECK(d.in2);
}

TEST(quadrature_counts_both_directions) {
    // forward: A leads B.  A rises while B low, A falls while B high.
    int count = 0;
    for (int i = 0; i < 10; ++i) {
        count += quadrature_step(true, false, false);
        count += quadrature_step(false, true, false);
    }
    CHECK_EQ(count, 20);
    for (int i = 0; i < 10; ++i) {  // backward: A rises while B high
        count += quadrature_step(true, true, false);
        count += quadrature_step(false, false, false);
    }
    CHECK_EQ(count, 0);
    CHECK_EQ(quadrature_step(true, false, true), -1);  // the mirrored wheel
}

TEST(battery_code_scale) {
    CHECK_EQ(battery_code(0, 3), 0);
    CHECK_EQ(battery_code(1023, 3), 255);  // 15 V saturates at 12.75 V
    // 7.4 V through 1:3 -> 2.4667 V -> adc 505 -> 148 (7.40 V)
    CHECK_EQ(battery_code(505, 3), 148);
}

TEST(radio_timing_model) {
    // 2 Mbps: (1 + 5 + 10 + 2) * 8 + 9 = 153 bits = 76.5 us
    CHECK_EQ(radio_air_us(DATA_RATE_RATE_2MBPS, 10), 77);
    CHECK_EQ(radio_air_us(DATA_RATE_RATE_1MBPS, 10), 153);
    CHECK_EQ(radio_air_us(DATA_RATE_RATE_250KBPS, 10), 612);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_2MBPS, 24), 1);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_2MBPS, 15), 0);
    CHECK_EQ(radio_min_retry_delay(DATA_RATE_RATE_250KBPS, 24), 5);
    const uint32_t ok = radio_ok_us(DATA_RATE_RATE_2MBPS, 10, 24);
    CHECK_EQ(ok, 300 + 130 + 77 + 130 + 133);
    const uint32_t w0 = radio_worst_us(DATA_RATE_RATE_2MBPS, 1, 0, 10, 24);
    CHECK_EQ(w0, 300 + (130 + 77 + 500));
    const uint32_t w3 = radio_worst_us(DATA_RATE_RATE_2MBPS, 1, 3, 10, 24);
    CHECK_EQ(w3, 300 + 4 * (130 + 77 + 500));
    METRIC("ok_us_2mbps", ok);
    METRIC("worst_us_2mbps_arc0", w0);
}

TEST(radio_retry_clamp_fits_the_tick) {
    const uint32_t budget = 10000 - 500;
    const uint8_t r12 = radio_clamp_retries(DATA_RATE_RATE_2MBPS, 1, 15, 12, 10, 24, budget);
    CHECK_EQ(r12, 0);
    const uint8_t r4 = radio_clamp_retries(DATA_RATE_RATE_2MBPS, 1, 15, 4, 10, 24, budget);
    CHECK(4u * radio_worst_us(DATA_RATE_RATE_2MBPS, 1, r4, 10, 24) <= budget);
    CHECK(4u * radio_worst_us(DATA_RATE_RATE_2MBPS, 1, r4 + 1, 10, 24) > budget);
    CHECK_EQ(r4, 1);  // 4 * (300 + 2 * 707) = 6856 <= 9500 < 4 * (300 + 3 * 707) = 9684
    CHECK_EQ(radio_clamp_retries(DATA_RATE_RATE_2MBPS, 1, 1, 1, 10, 24, budget), 1);  // <= wanted
    METRIC("retries_4_robots", r4);
}
