// radio_v2.h: the radio schedule v2 (issue 14): broadcast command groups, telemetry in slots.
//
// Layouts and timing are specified in protocol/README.md ("Radio leg v2") and argued with the
// cycle and air-time budget in firmware/README.md ("Radio schedule v2").  In short, per tick:
//   1. the host sends its commands as COMMAND_BATCH serial frames (4 command units each);
//   2. the gateway relays each batch AT ONCE as no-ACK broadcast GROUP packets (2 units each, to
//      the broadcast address), streamed back to back from the TX FIFO;
//   3. after the tick's last batch, each commanded robot sends its UPLINK (TELEMETRY + auth
//      trailer) without ACK to the gateway's address in its slot: the slot number rides in the
//      GROUP packet, its start is timed from the end of that packet (window_us + slot * SLOT_US);
//   4. the gateway relays each UPLINK to the host as it arrives.
// A command UNIT is 14 bytes, copied verbatim host -> serial -> radio (the gateway never holds
// keys): robot:u8 duty_left:i16 duty_right:i16 flags:u8 expiry_ms:u16 | ctr_lo:u16 tag:4.  The
// last 6 bytes are the authentication trailer agreed with the authentication issue; ctr_lo is
// the command's seq.  Everything here is pure logic (no hardware), host-testable.
#ifndef DAFTC_FW_RADIO_V2_H
#define DAFTC_FW_RADIO_V2_H

#include <stddef.h>
#include <stdint.h>

#include "daftc_protocol.h"

namespace daftc {
namespace fw {
namespace v2 {

// ---- layouts (protocol/README.md "Radio leg v2") -------------------------------------------
constexpr uint8_t AUTH_TRAILER = 6u;   // ctr_lo:u16 LE + tag:4 (AES-128-CMAC truncated)
constexpr uint8_t UNIT_BODY = 8u;      // robot duty_left duty_right flags expiry_ms
constexpr uint8_t UNIT_SIZE = UNIT_BODY + AUTH_TRAILER;  // 14
constexpr uint8_t NO_ROBOT = 0xFFu;    // an unused unit of a COMMAND_BATCH
constexpr uint8_t NO_SLOT = 0xFFu;     // GROUP.slot0: these robots get no slot this tick

constexpr uint8_t MSG_GROUP = 0x13u;   // radio, gateway -> every robot, no ACK
constexpr uint8_t MSG_UPLINK = 0x15u;  // radio, robot -> gateway, no ACK, in the robot's slot
constexpr uint8_t GROUP_HEADER = 4u;   // id, window_us:u16, slot0
constexpr uint8_t UNITS_PER_GROUP = 2u;
constexpr uint8_t GROUP_MAX = GROUP_HEADER + UNITS_PER_GROUP * UNIT_SIZE;  // 32
// UPLINK: id, robot, the 23 TELEMETRY radio field bytes, auth_failures (the robot's count of what
// it refused for authentication, wraps), trailer.  The tag covers robot..auth_failures.
constexpr uint8_t TELEMETRY_FIELDS = static_cast<uint8_t>(TELEMETRY_RADIO_BODY_SIZE - 1u);  // 23
constexpr uint8_t UPLINK_COVERED = static_cast<uint8_t>(1u + TELEMETRY_FIELDS + 1u);  // 25
constexpr uint8_t UPLINK_SIZE = static_cast<uint8_t>(1u + UPLINK_COVERED + AUTH_TRAILER);  // 32
// Serial COMMAND_BATCH payload: flags:u8 (bit 0 FIRST: the host tick's first batch) + 4 units.
constexpr uint8_t BATCH_UNITS = 4u;
constexpr uint8_t BATCH_FIRST = 0x01u;
constexpr uint8_t BATCH_PAYLOAD = static_cast<uint8_t>(1u + BATCH_UNITS * UNIT_SIZE);  // 57
// Serial TELEMETRY_V2 payload: the UPLINK after its id byte, verbatim.
constexpr uint8_t TELEMETRY_V2_PAYLOAD = static_cast<uint8_t>(UPLINK_SIZE - 1u);  // 31

static_assert(MSG_COMMAND_BATCH == 0x14u && MSG_TELEMETRY_V2 == 0x16u, "definition.yaml ids");
static_assert(COMMAND_BATCH_PAYLOAD_SIZE == 57u, "COMMAND_BATCH = flags + 4 units");
static_assert(TELEMETRY_V2_PAYLOAD_SIZE == TELEMETRY_V2_PAYLOAD, "TELEMETRY_V2 = the UPLINK after its id");
static_assert(GROUP_MAX <= RADIO_MAX_PAYLOAD, "a GROUP packet fits one nRF24L01 payload");
static_assert(UPLINK_SIZE <= RADIO_MAX_PAYLOAD, "an UPLINK fits one nRF24L01 payload");
static_assert(BATCH_PAYLOAD <= MAX_PAYLOAD, "a COMMAND_BATCH fits one serial frame");
static_assert(TELEMETRY_V2_PAYLOAD <= MAX_PAYLOAD, "a TELEMETRY_V2 fits one serial frame");

// ---- addresses: the 5th byte (MSByte) names the node, as in v1 -------------------------------
constexpr uint8_t BROADCAST_ADDRESS_BYTE = 0xFFu;  // robots' pipe 0, auto-ack off
constexpr uint8_t GATEWAY_ADDRESS_BYTE = 0xFEu;    // the gateway's pipe 1 (PRX), auto-ack off

// ---- timing (microseconds; radio_timing.h's model) ---------------------------------------------
// One telemetry slot: an UPLINK's air time at 2 Mbps (165 us) + guard for the robot's timing
// (it polls RX_DR) + what the gateway's serial line needs to carry one 37-byte TELEMETRY_V2
// frame (370 us at 1 Mbaud): the serial line, not the air, sets the slot.
constexpr uint16_t SLOT_US = 370u;
// From a batch frame's last byte to its last GROUP packet's end: decode + SPI + TX settling +
// two packets on air (firmware/README.md, budget).
constexpr uint16_t RELAY_US = 700u;
// Spacing of the host's COMMAND_BATCH frames as the gateway relays them: one frame (63 bytes
// encoded) on the wire at 1 Mbaud is 630 us with 10-bit bytes (8N1), 693 us in simavr (which
// counts 11 bits a byte), plus decode jitter.  A batch relayed later than the plan allows gets
// no slots (its robots still get their commands), so this errs on the late side.
constexpr uint16_t BATCH_FRAME_US = 720u;
// The first slot opens at least this long after the first batch was relayed.  A robot reads its
// IMU and seals its UPLINK IMU_LEAD_US = 2 100 us before its slot (robot_main.cpp: I2C read
// ~450 us + a CMAC seal ~930 us), and only if its GROUP came early enough for that; slot 0's
// robot hears its GROUP at the earliest RELAY_US after the relay began, so 700 + 2 100 us plus
// the robot's poll latency (~100 us): with less (1 500 us until issue 14's third round) the first
// batch's robots always sent the sample of the previous tick (telemetry age ~20 ms at 4 robots).
constexpr uint16_t ROBOT_PREP_US = 2900u;
// The gateway listens this long past the last slot's start: the robots time their slots from
// when they READ the GROUP packet (poll latency) and start their RF24 write UPLINK_LEAD_US ahead
// of a slot, so their packets land up to ~0.4 ms after the gateway's nominal slot; with one slot
// of guard the LAST slot's UPLINK was missed whenever the gateway was idle at the window's end
// (the "dead robot costs its packet-mate" defect: with robot 2 of 4 dead, robot 3's slot was the
// last one heard, and the gateway, no longer busy relaying robot 2, closed the window first).
constexpr uint16_t WINDOW_GUARD_US = 800u;
// The window never runs past the tick's first batch + tick_us - this: the next tick's first
// batch is relayed then (half-duplex radio), and a window that overran made every later tick late.
constexpr uint16_t WINDOW_END_MARGIN_US = 300u;
// Kept free at the tick's end (LINK_STATS, host jitter).
constexpr uint16_t TICK_RESERVE_US = 700u;
// The robot turns its radio to TX this long before its slot (PLL settling).
constexpr uint16_t ROBOT_TX_LEAD_US = 130u;

// A command unit, decoded (the trailer is kept raw: the gateway copies it, the seam checks it).
struct CommandUnit {
    uint8_t robot;
    int16_t duty_left;
    int16_t duty_right;
    uint8_t flags;
    uint16_t expiry_ms;
    uint16_t ctr_lo;
    uint8_t tag[4];
};

// Decodes and range-checks one 14-byte unit (robot 0..31, duties -255..255, flags only defined
// bits, expiry 1..1000).  NO_ROBOT is STATUS_ERR_RANGE too (callers skip it first).
Status unit_decode(const uint8_t* in, CommandUnit* out);
// unit_decode's checks on the 14 bytes, without decoding (the gateway's path: it only copies).
inline bool unit_ok(const uint8_t* in) {
    if (in[0] > 31u) return false;
    const int16_t l = static_cast<int16_t>(in[1] | (static_cast<uint16_t>(in[2]) << 8));
    const int16_t r = static_cast<int16_t>(in[3] | (static_cast<uint16_t>(in[4]) << 8));
    if (l < -255 || l > 255 || r < -255 || r > 255) return false;
    if ((in[5] & static_cast<uint8_t>(~COMMAND_FLAGS_MASK)) != 0u) return false;
    const uint16_t e = static_cast<uint16_t>(in[6] | (static_cast<uint16_t>(in[7]) << 8));
    return e >= 1u && e <= 1000u;
}
// Writes the 14 bytes of u (no check; tests and tools).
void unit_encode(const CommandUnit& u, uint8_t* out);

// ---- the authentication seam ---------------------------------------------------------------------
// dir 0 = host -> robot (command units), 1 = robot -> host (UPLINK).  The authentication issue
// implements this with AES-128-CMAC (firmware/src/logic/auth.*); the schedule only calls it.
enum AuthDir : uint8_t { AUTH_DIR_DOWN = 0u, AUTH_DIR_UP = 1u };
enum AuthVerdict : uint8_t {
    AUTH_OK = 0u,
    AUTH_BAD_TAG = 1u,
    AUTH_REPLAY = 2u,   // counter not newer than the last one opened
    AUTH_BAD_LEN = 3u,
};
class AuthSeam {
public:
    // unit[0..len) is the covered part; writes ctr_lo + tag at unit[len..len+6) and returns
    // len + AUTH_TRAILER, or 0 when cap < len + 6.  Advances this direction's counter.
    virtual uint8_t seal(uint8_t robot, uint8_t dir, uint8_t* unit, uint8_t len, uint8_t cap) = 0;
    // unit[0..len) is covered part + trailer (len >= 6).  AUTH_OK: *ctr = the 32-bit counter.
    virtual uint8_t open(uint8_t robot, uint8_t dir, const uint8_t* unit, uint8_t len,
                         uint32_t* ctr) = 0;
protected:
    ~AuthSeam() {}
};

// NOT SECURE, a placeholder until the authentication issue lands: the tag is 4 zero bytes and a
// zero tag is accepted; the counter is ctr_lo extended to 32 bits (newer = the 16-bit rule of
// seq.h), so a replayed (not newer) unit is still refused.
class NullAuth : public AuthSeam {
public:
    NullAuth() : up_ctr_(0u), last_down_(0u), have_down_(false) {}
    uint8_t seal(uint8_t robot, uint8_t dir, uint8_t* unit, uint8_t len, uint8_t cap) override;
    uint8_t open(uint8_t robot, uint8_t dir, const uint8_t* unit, uint8_t len,
                 uint32_t* ctr) override;
private:
    uint32_t up_ctr_;
    uint32_t last_down_;
    bool have_down_;
};

// ---- GROUP packets (gateway -> robots) ------------------------------------------------------------
// Packs n (1..2) units into out (GROUP_MAX bytes); returns the packet length (0 if n is bad).
uint8_t group_pack(const uint8_t* units, uint8_t n, uint8_t slot0, uint16_t window_us,
                   uint8_t* out);

struct GroupEntry {
    CommandUnit unit;
    uint8_t slot;        // NO_SLOT: no telemetry slot this tick
    uint16_t window_us;  // from the packet's end to slot 0's start
    uint8_t offset;      // of the unit in the packet (for the seam)
};
// Finds `robot`'s unit in a GROUP body.  STATUS_OK: found and valid; STATUS_ERR_LENGTH /
// STATUS_ERR_UNKNOWN_ID: not a GROUP body (counted by the caller); STATUS_ERR_RANGE: its unit is
// out of range; STATUS_NEED_MORE: a good GROUP without a unit for this robot (not an error).
Status group_find(const uint8_t* body, uint8_t len, uint8_t robot, GroupEntry* out);

// When the robot's slot starts (and it must start sending ROBOT_TX_LEAD_US before).
inline uint32_t slot_start_us(uint32_t packet_end_us, uint16_t window_us, uint8_t slot) {
    return packet_end_us + window_us + static_cast<uint32_t>(slot) * SLOT_US;
}

// ---- UPLINK (robot -> gateway) ------------------------------------------------------------------
// The robot's UPLINK: id, robot, telemetry radio fields (TELEMETRY radio body without its id),
// auth_failures, sealed by the seam.  Returns UPLINK_SIZE, or 0 on a bad body or a seam failure.
uint8_t uplink_pack(uint8_t robot, const uint8_t* telemetry_body, uint8_t body_len,
                    uint8_t auth_failures, AuthSeam& auth, uint8_t* out, uint8_t cap);
// Gateway: checks an UPLINK (id, length, robot = the slot's, TELEMETRY fields in range) and
// writes the TELEMETRY_V2 serial payload (31 bytes).  The tag is not checked (no keys here).
Status uplink_to_serial(const uint8_t* body, uint8_t len, uint8_t expected_robot,
                        uint8_t* payload, uint8_t cap);

// Gateway fast path (the one the gateway runs): the same checks as uplink_to_serial, and the
// whole serial TELEMETRY_V2 FRAME (COBS(version | id | payload | CRC-16) + 0x00, byte for byte
// what frame_encode writes) built straight from the UPLINK bytes in one pass, without decoding
// the telemetry into a struct and encoding it again.  Returns the frame's length, or 0 with the
// reason in *why (the status uplink_to_serial returns).  cap >= UPLINK_FRAME_MAX.
constexpr uint8_t UPLINK_FRAME_MAX = static_cast<uint8_t>(TELEMETRY_V2_PAYLOAD + FRAME_OVERHEAD + 2u);
uint8_t uplink_frame(const uint8_t* body, uint8_t len, uint8_t expected_robot, uint8_t* out,
                     uint8_t cap, Status* why);

// ---- the tick plan (the budget firmware/README.md argues) --------------------------------------
struct TickPlan {
    uint8_t robots;
    uint8_t batches;       // COMMAND_BATCH frames from the host
    uint8_t packets;       // GROUP packets on air
    uint8_t slots;         // telemetry slots that fit this tick (<= robots, even unless == robots)
    uint32_t command_phase_us;  // first batch's end -> last GROUP's end
    uint32_t telemetry_us;      // slots * SLOT_US
    uint32_t used_us;           // command_phase + telemetry + reserve, from the first batch's end
    uint32_t group_air_us;      // air time of the GROUP packets (streamed, one settling)
};
TickPlan plan_tick(uint8_t robots, uint8_t data_rate, uint32_t tick_us);

// Slot of the tick's p-th GROUP packet (p = 0..packets-1) with slots rotating by packet: rot is
// the rotation (in packets) of this tick.  Returns slot0 for the packet or NO_SLOT.
uint8_t packet_slot0(uint8_t p, uint8_t packets, uint8_t rot, uint8_t slots);

// ---- the gateway's per-tick state (what it needs to relay batches and check slots) -----------
class TickAssembler {
public:
    TickAssembler();
    // A new host tick: first batch's last byte at now_us; team of n robots, `slots` that fit.
    void reset(uint32_t now_us, uint8_t robots, uint8_t slots);
    // The units of one COMMAND_BATCH payload (after its checks): writes GROUP packets into
    // out[0..max_out) (each GROUP_MAX bytes, lengths in lens[]); returns how many.  Units for
    // NO_ROBOT are skipped, the others packed in pairs in batch order (a lone last unit alone).
    // `now_us`: when the packets go to the radio; each packet's window_us is counted from its
    // expected end.  A packet that would end after the window started gets NO_SLOT.
    // skip: bit j set = leave unit j out (a robot outside the team).
    uint8_t add_batch(const uint8_t* payload, uint32_t now_us, uint8_t (*out)[GROUP_MAX],
                      uint8_t* lens, uint8_t max_out, uint8_t skip = 0u);
    // Who owns a slot (NO_ROBOT if none) and when the window starts.
    uint8_t slot_robot(uint8_t slot) const {
        return slot < MAX_SLOTS ? slot_robot_[slot] : NO_ROBOT;
    }
    uint32_t window_start_us() const { return window_start_us_; }
    uint32_t tick_start_us() const { return tick_start_us_; }
    uint8_t units() const { return units_; }
    uint8_t packets() const { return packets_; }
    uint8_t rotation() const { return rot_; }
    void set_rotation(uint8_t rot) { rot_ = rot; }

private:
    static constexpr uint8_t MAX_SLOTS = DAFTC_DEFAULT_MAX_ROBOTS;  // slots <= team <= max_robots
    uint32_t window_start_us_;
    uint32_t tick_start_us_;  // the first batch's relay (reset's now_us)
    uint16_t group_air_us_;   // one full GROUP packet on air at 2 Mbps (computed once)
    uint8_t slot_robot_[MAX_SLOTS];
    uint8_t robots_;
    uint8_t slots_;
    uint8_t units_;       // units seen this tick
    uint8_t packets_;     // packets built this tick
    uint8_t rot_;
};

}  // namespace v2
}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_RADIO_V2_H
