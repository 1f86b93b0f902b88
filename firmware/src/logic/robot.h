// robot.h: the robot's logic: radio bodies in, motor duties and ACK payloads out (host-testable).
//
// The first ACK payload after boot is READY (protocol version, schema hash, capabilities); once a
// packet has arrived (and so has carried it), every ACK payload is a fresh TELEMETRY, built right
// after each received packet from the newest sensor sample.  COMMAND and ESTOP go through Safety.
#ifndef DAFTC_FW_ROBOT_H
#define DAFTC_FW_ROBOT_H

#include <stdint.h>

#include "daftc_protocol.h"
#include "radio_v2.h"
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
    RX_NOT_MINE,        // v2: a good GROUP packet without a unit for this robot
};

struct RobotCounters {
    uint16_t rx;        // bodies received
    uint16_t bad;       // RX_BAD
    uint16_t stale;     // RX_COMMAND_STALE
    uint16_t auth_refused;  // v2 units the auth seam refused (bad tag, replay)
    uint16_t v1_refused;    // v1 COMMAND/ESTOP bodies a keyed robot refused (count_v1_refused)
};

// A unit for this robot that the seam refused still gets its slot's UPLINK (so a host whose key
// or counter is wrong hears the robot and can name the problem, and learns the robot's counter
// after a REPLAY), but only when no unit opened for REFUSED_UPLINK_QUIET_MS and at most one such
// UPLINK per REFUSED_UPLINK_QUIET_MS: forged GROUPs never move a working robot's slot, and an
// attacker makes a robot spend at most 10 counters a second (its EEPROM reservation, §4).
constexpr uint16_t REFUSED_UPLINK_QUIET_MS = 100u;

// What a v2 GROUP packet meant for this robot (Robot::on_group).
struct GroupResult {
    RxKind kind;         // RX_COMMAND_APPLIED / STALE / ESTOP (an ESTOP-flag unit) / BAD / NOT_MINE
    bool mine;           // the packet carried a unit for this robot
    bool has_slot;       // ... and a telemetry slot this tick
    uint32_t slot_us;    // the slot's start (micros() of the robot), valid with has_slot
    bool refused;        // the unit failed authentication (its slot: REFUSED_UPLINK_QUIET_MS)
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

    // ---- radio schedule v2 (radio_v2.h) ----
    // A body received on the broadcast pipe; end_us = micros() when it was seen (the packet's
    // end, less the polling delay).  Its unit for this robot goes through the auth seam
    // (dir 0); the unit is newer only if its FULL 32-bit counter (what the seam returns, as
    // auth_open reconstructs it) is above the last applied one, then Safety applies it (seq =
    // the counter's low 16 bits, for TELEMETRY.last_command_seq).  Not seq.h's 16-bit rule on
    // ctr_lo: a counter jump >= 32768 (lost units, a host restart re-basing its counter) would
    // read as older, and a unit 32768..65535 counters old as newer.  A packet without a unit
    // for us is not an error.
    GroupResult on_group(const uint8_t* body, uint8_t len, uint32_t now_ms, uint32_t end_us,
                         v2::AuthSeam& auth);
    // This slot's UPLINK (TELEMETRY sealed by the seam, dir 1) into out; returns its length
    // (v2::UPLINK_SIZE) or 0.
    // Its auth_failures byte is (auth_refused + v1_refused) mod 256.
    uint8_t build_uplink(const Sensors& s, v2::AuthSeam& auth, uint8_t* out, uint8_t cap);
    // The v1 gate of a keyed robot (auth_seam.h RobotAuth::v1_allowed) refused a body: counted
    // here so that UPLINK's auth_failures reports it.
    void count_v1_refused() { ++counters_.v1_refused; }
    uint8_t auth_failures() const {
        return static_cast<uint8_t>((counters_.auth_refused + counters_.v1_refused) & 0xFFu);
    }

    const Safety& safety() const { return safety_; }
    const RobotCounters& counters() const { return counters_; }
    uint8_t robot_id() const { return robot_id_; }

private:
    Safety safety_;
    RobotCounters counters_;
    uint16_t capabilities_;
    uint8_t robot_id_;
    uint32_t last_ctr_;  // v2: the 32-bit counter of the last applied unit (valid with have_ctr_)
    uint32_t last_open_ms_;     // v2: when a unit for us last opened (valid with have_open_)
    uint32_t refused_slot_ms_;  // v2: when a refused unit last got a slot (valid with have_refused_slot_)
    uint8_t telemetry_seq_;
    bool got_packet_;
    bool have_ctr_;
    bool have_open_;
    bool have_refused_slot_;
};

// TELEMETRY (radio body, robot field dropped) from a sample and the safety status.
Status telemetry_pack(const Sensors& s, uint8_t seq, uint16_t timestamp_ms,
                      uint16_t last_command_seq, uint8_t status, uint8_t* out, uint8_t cap,
                      uint8_t* len);

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_ROBOT_H
