// robot.h: the robot's logic: radio bodies in, motor duties and ACK payloads out (host-testable).
//
// The first ACK payload after boot is READY (protocol version, schema hash, capabilities); once a
// packet has arrived (and so has carried it), every ACK payload is a fresh TELEMETRY, built right
// after each received packet from the newest sensor sample.  COMMAND and ESTOP go through Safety.
#ifndef DAFTC_FW_ROBOT_H
#define DAFTC_FW_ROBOT_H

#include <stdint.h>

#include "daftc_protocol.h"
#include "safety.h"

namespace daftc {
namespace fw {

struct Sensors {
    int16_t accel[3];  // MPU-6050 raw, x y z
    int16_t gyro[3];
    bool imu_ok;       // the last IMU read succeeded (else the fields hold the previous sample)
    int16_t encoder_left;
    int16_t encoder_right;
    uint8_t battery;   // TELEMETRY.battery code
    uint32_t sample_ms;  // millis() when the IMU sample was taken (TELEMETRY.timestamp_ms)
};

enum RxKind : uint8_t {
    RX_COMMAND_APPLIED = 0,
    RX_COMMAND_STALE,   // seq not newer: ignored
    RX_ESTOP,
    RX_BAD,             // not a valid radio body for a robot (counted)
};

struct RobotCounters {
    uint16_t rx;        // bodies received
    uint16_t bad;       // RX_BAD
    uint16_t stale;     // RX_COMMAND_STALE
};

class Robot {
public:
    // reset_status: TELEMETRY_STATUS_WATCHDOG_RESET / BROWNOUT_RESET of the last reset.
    void init(uint8_t robot_id, uint8_t reset_status, uint16_t failsafe_ms,
              uint16_t capabilities);
    RxKind on_radio(const uint8_t* body, uint8_t len, uint32_t now_ms);
    void update(uint32_t now_ms) { safety_.update(now_ms); }
    // The next ACK payload (radio body) into out; returns its length (0 on error).
    uint8_t build_ack(const Sensors& s, uint8_t* out, uint8_t cap);

    const Safety& safety() const { return safety_; }
    const RobotCounters& counters() const { return counters_; }
    uint8_t robot_id() const { return robot_id_; }

private:
    Safety safety_;
    RobotCounters counters_;
    uint16_t capabilities_;
    uint8_t robot_id_;
    uint8_t telemetry_seq_;
    bool got_packet_;
};

// TELEMETRY (radio body, robot field dropped) from a sample and the safety status.
Status telemetry_pack(const Sensors& s, uint8_t seq, uint16_t timestamp_ms,
                      uint16_t last_command_seq, uint8_t status, uint8_t* out, uint8_t cap,
                      uint8_t* len);

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_ROBOT_H
