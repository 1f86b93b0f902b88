// robot_io.h: the robot's pure conversions: motor drive, quadrature step, battery code.
#ifndef DAFTC_FW_ROBOT_IO_H
#define DAFTC_FW_ROBOT_IO_H

#include <stdint.h>

namespace daftc {
namespace fw {

// One H-bridge channel (TB6612FNG): duty sign is direction, |duty| the 8-bit PWM compare value.
struct MotorDrive {
    uint8_t pwm;  // 0..255, Timer0 OCR0x
    bool in1;
    bool in2;
};

// duty in -255..255 (clamped); 0 coasts (IN1 = IN2 = low).
inline MotorDrive motor_drive(int16_t duty) {
    MotorDrive d;
    if (duty > 255) duty = 255;
    if (duty < -255) duty = -255;
    d.pwm = static_cast<uint8_t>(duty < 0 ? -duty : duty);
    d.in1 = duty > 0;
    d.in2 = duty < 0;
    return d;
}

// Quadrature, 2x decoding on channel A's edges: called on every A change with both levels.
// Forward (A leads B) counts up.  invert flips the sign (the mirrored wheel).
inline int8_t quadrature_step(bool a, bool b, bool invert) {
    const int8_t s = (a != b) ? 1 : -1;
    return invert ? static_cast<int8_t>(-s) : s;
}

// 10-bit ADC reading (5 V reference) behind a 1:divider resistor divider -> TELEMETRY.battery
// (50 mV steps, saturating at 255 = 12.75 V).  code = adc * 5 V * divider / 1023 / 0.05 V.
inline uint8_t battery_code(uint16_t adc, uint8_t divider) {
    const uint32_t code = (static_cast<uint32_t>(adc) * 100u * divider + 511u) / 1023u;
    return code > 255u ? 255u : static_cast<uint8_t>(code);
}

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_ROBOT_IO_H
