// gateway.h: the gateway's logic: serial protocol, team table, radio schedule (host-testable).
//
// Serial (host <-> gateway):
//   * READY at begin() and in answer to HELLO (and to a frame with another protocol version, whose
//     sender can still read READY's frozen prefix); a HELLO with another schema hash also gets
//     ERROR(schema_mismatch).
//   * COMMAND: held per robot (newest received wins) until its expiry.
//   * ESTOP: every held command dropped, an ESTOP body queued for every robot and sent at once
//     (an immediate extra tick); resent every tick to each robot until that robot ACKs it; held
//     commands arriving after it are sent once the robot has ACKed the ESTOP.
//   * CONFIG / ROBOT_ADDRESS: answered ERROR(ok) once applied (CONFIG's detail = effective ARC in
//     the low byte, effective ARD in the high byte), or refused with ERROR(out_of_range |
//     unknown_robot | not_configured).  A CONFIG is applied between ticks: while one waits, the
//     gateway stops reading the serial line, so the frames after it see the new team.
//   * Bad frames are counted (the decoder's counters + range errors + receive overruns) and
//     reported in every LINK_STATS; the gateway keeps going.
// Radio schedule, every tick (CONFIG.tick_us):
//   * each robot (in a rotating order) gets one transaction: its pending ESTOP, else its held
//     command re-encoded with the expiry that remains (never one past its expiry), else nothing;
//   * ARC is clamped so that n worst-case (all-failing) transactions fit in the tick minus
//     GATEWAY_TICK_RESERVE_US and n * GATEWAY_CPU_PER_ROBOT_US; a transaction whose worst case would end after the tick is
//     deferred (counted), except the tick's first, and the order rotates by one every tick, so
//     every robot is served within n ticks whatever happens;
//   * the serial line is drained between transactions and while the radio waits, and the ACK
//     payload of one transaction is relayed while the next one is on the air;
//   * ACK payloads: TELEMETRY relayed with the robot address, READY checked (version and schema
//     hash; a mismatch is reported as ERROR(version_mismatch | schema_mismatch, detail=robot));
//   * one LINK_STATS per tick, round-robin over the team.
#ifndef DAFTC_FW_GATEWAY_H
#define DAFTC_FW_GATEWAY_H

#include <stddef.h>
#include <stdint.h>

#include "daftc_protocol.h"
#include "frame_fast.h"
#include "fw_config.h"
#include "ports.h"
#include "radio_v2.h"

namespace daftc {
namespace fw {

constexpr uint8_t GATEWAY_MAX_ROBOTS = DAFTC_MAX_ROBOTS;
// Time kept free at the end of a tick for LINK_STATS, READY and the serial line.
constexpr uint32_t GATEWAY_TICK_RESERVE_US = 500u;
// CPU time per robot per tick on the AVR (draining its COMMAND, relaying its TELEMETRY through
// the UART driver), measured by `make cycles`: 4,049 + 7,085 + ~3,260 = ~14,400 cycles (900 us)
// at -Os, rounded up.  The retry clamp leaves it free.
constexpr uint32_t GATEWAY_CPU_PER_ROBOT_US = 950u;
// Extra time a radio port may wait beyond the modelled worst case before giving up.
constexpr uint32_t GATEWAY_RADIO_MARGIN_US = 500u;

enum SlotState : uint8_t {
    SLOT_HELD = 0x01,            // cmd holds an unexpired command
    SLOT_ESTOP_PENDING = 0x02,   // an ESTOP still has to be ACKed by this robot
    SLOT_READY_SEEN = 0x04,      // the robot's READY arrived
    SLOT_ADDRESS_SET = 0x08,     // address set by ROBOT_ADDRESS (else address_base + robot)
    SLOT_SIGNAL_OK = 0x10,       // last RPD bit
};

// The newest COMMAND from the host, without its robot field (the slot knows it).
struct HeldCommand {
    uint16_t seq;
    int16_t duty_left;
    int16_t duty_right;
    uint8_t flags;
    uint16_t expiry_ms;
};

// One robot of the team (34 bytes on the AVR: RAM is what limits the team size).
struct Slot {
    uint8_t robot;         // team address 0..31
    uint8_t state;         // SlotState bits
    uint8_t address[5];    // radio address (LSB first, as written to the nRF24L01)
    HeldCommand cmd;       // valid while SLOT_HELD
    uint16_t received_ms;  // millis() mod 2^16 at reception (expiry <= 1000 ms, checked each tick)
    uint32_t sent;
    uint32_t acked;
    uint32_t retries;
    uint32_t lost;
};

struct GatewayCounters {
    uint16_t range_errors;     // good frames whose fields were out of range
    uint16_t wrong_direction;  // good frames of messages the gateway never receives
    uint16_t overruns;         // receive bytes lost to a full buffer
    uint16_t deferred;         // transactions pushed to a later tick by the deadline check
    uint16_t tick_overruns;    // ticks that started a whole period late
    uint16_t expired;          // held commands dropped at their expiry
    uint16_t ack_errors;       // ACK payloads that were not a valid radio body
    uint16_t tx_dropped;       // frames the serial port did not take whole
    uint32_t ticks;
    uint32_t telemetry;        // TELEMETRY relayed to the host
    // radio schedule v2
    uint16_t v2_batches;       // COMMAND_BATCH frames relayed
    uint16_t v2_groups;        // GROUP packets handed to the radio
    uint16_t v2_tx_failed;     // broadcasts the radio did not send
    uint16_t v2_ticks;         // telemetry windows run
    uint16_t v2_uplinks;       // UPLINKs relayed as TELEMETRY_V2
    uint16_t v2_bad_uplinks;   // bodies heard in the window that were not the slot's UPLINK
};

class Gateway {
public:
    Gateway(Clock& clock, SerialPort& serial, RadioPort& radio)
        : clock_(clock), serial_(serial), radio_(radio), extra_caps_(0u) {}

    // Default config (fw_config.h), empty team, READY sent.
    void begin();
    // Call from loop(): serve_serial(), then runs a tick when due.
    void poll();
    // Applies a waiting CONFIG, drains the serial line, sends a READY that is due; never ticks
    // (a simulator that owns the time calls it while it feeds bytes between ticks).
    void serve_serial();
    // Capability bits READY adds to CAPABILITIES_RADIO (the hardware layer's: an emulator says
    // EMULATED); call before begin().
    void set_extra_capabilities(uint16_t caps) { extra_caps_ = caps; }
    // Drains the serial line into the frame decoder (also called while the radio waits);
    // returns whether it read any byte.
    bool drain_serial();

    // ---- introspection (tests, tools) ----
    uint8_t team_size() const { return n_; }
    const Slot* slot(uint8_t i) const { return i < n_ ? &slots_[i] : nullptr; }
    const Slot* slot_for_robot(uint8_t robot) const;
    const GatewayCounters& counters() const { return counters_; }
    const DecoderCounters& decoder_counters() const { return dec_.d.counters; }
    uint8_t effective_retries() const { return retries_eff_; }
    uint8_t effective_retry_delay() const { return retry_delay_eff_; }
    uint32_t worst_transaction_us() const { return worst_us_; }
    uint32_t tick_us() const { return tick_us_; }
    bool radio_ok() const { return radio_ok_; }
    // v2: a COMMAND_BATCH arrived since the last CONFIG (the host's batches pace the ticks)
    bool v2_mode() const { return v2_mode_; }
    // v2: a decoded COMMAND_BATCH waits for poll() to relay it (the serial line is not read meanwhile)
    bool v2_batch_pending() const { return v2_batch_pending_; }
    const v2::TickAssembler& v2_tick() const { return v2_tick_; }
    uint8_t v2_slots() const { return v2_slots_; }

private:
    Clock& clock_;
    SerialPort& serial_;
    RadioPort& radio_;
    RunDecoder dec_;  // the generated FrameDecoder + its running CRC (frame_fast.h)
    Slot slots_[GATEWAY_MAX_ROBOTS];
    const uint8_t* pending_cfg_;  // a checked CONFIG payload, still in dec_.d.buf (see drain_serial)
    GatewayCounters counters_;
    uint32_t next_tick_us_;
    uint32_t worst_us_;
    uint16_t tick_us_;
    uint16_t extra_caps_;
    uint8_t n_;
    uint8_t rr_;         // first slot of the next tick
    uint8_t stats_rr_;   // slot of the next LINK_STATS
    uint8_t retries_eff_;
    uint8_t retry_delay_eff_;
    uint8_t estop_reason_;
    bool configured_;     // a CONFIG was applied
    bool config_pending_;
    bool estop_now_;
    bool ready_pending_;
    bool radio_ok_;
    // ---- radio schedule v2 ----
    v2::TickAssembler v2_tick_;
    const uint8_t* v2_batch_;  // a checked batch waiting for poll(), still in dec_.d.buf (no byte
                               // is pushed until it is relayed, as for a pending CONFIG)
    uint8_t v2_skip_;          // its units not to relay (bit j: unit j's robot is not in the team)
    uint8_t base_[4];       // CONFIG address_base: broadcast = base + 0xFF, gateway = base + 0xFE
    uint8_t data_rate_;
    uint8_t v2_slots_;      // slots that fit a tick (plan_tick)
    uint8_t v2_rot_;
    uint32_t v2_answered_;  // slots whose UPLINK was relayed this window
    uint32_t v2_given_;     // slots given to a robot this window
    uint32_t team_mask_;    // bit r: robot r has a slot (the CONFIG's robot_mask as applied)
    bool v2_mode_;
    bool v2_batch_pending_;
    bool v2_window_pending_;
    bool v2_stats_due_;       // the last window's LINK_STATS, sent once no batch waits
    void follow_frame();
    void handle_command_batch(const uint8_t* payload, size_t len);
    void relay_batch(uint32_t now_us);
    void run_window();
    static void uplink_sink(void* ctx, const uint8_t* body, uint8_t len, uint32_t at_us);
    static void window_idle(void* ctx);
    static bool window_done(void* ctx);
    static bool window_ready(void* ctx);

    struct TickIdle {
        Gateway* gateway;
        Slot* slot;                 // an ACK payload waiting to be relayed, or nullptr
        const RadioResult* result;  // where it is
    };
    static void tick_idle(void* ctx);
    void flush_pending(TickIdle* t);
    void handle_frame(uint8_t msg_id, const uint8_t* payload, size_t len);
    void handle_command(const uint8_t* payload, size_t len);
    void handle_estop(const uint8_t* payload, size_t len);
    void handle_config(const uint8_t* payload, size_t len);
    void handle_robot_address(const uint8_t* payload, size_t len);
    void apply_config(const Config& c, bool answer);
    void run_tick(uint32_t start_us);
    bool build_body(Slot& s, uint32_t now_ms, uint8_t* body, uint8_t* len, bool* is_estop);
    void account(Slot& s, const RadioResult& r, bool is_estop);
    void handle_ack(Slot& s, const uint8_t* ack, uint8_t len);
    void send_ready();
    void send_error(uint8_t code, uint8_t ref_id, uint16_t ref_seq, uint16_t detail);
    void send_link_stats();
    void send_frame(uint8_t msg_id, const uint8_t* payload, size_t len);
    Slot* find_slot(uint8_t robot);
};

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_GATEWAY_H
