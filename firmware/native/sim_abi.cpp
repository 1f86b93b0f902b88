// sim_abi.cpp: the firmware's own gateway and robot logic (src/logic, compiled unchanged) behind a
// small C ABI for the emulator (sim_robot/native.py loads it with ctypes), the way ArduPilot's and
// PX4's SITL run the flight code on a PC: only the hardware layer is simulated here.
//
// The ports (src/logic/ports.h) are implemented over simulated time owned by the caller:
//   Clock       a microsecond counter the caller sets between ticks; the radio port advances it
//               during a transaction.  The logic's own CPU time is not modelled (it runs in zero
//               simulated time).
//   SerialPort  host bytes handed in by dg_gw_feed (all available at once: no RX-ring overrun);
//               written frames go to a caller-owned buffer (a frame that does not fit whole is
//               refused, and the gateway counts it in tx_dropped).
//   RadioPort   finds the robot listening on the transaction's address (its 5-byte address and
//               the radio channel / data rate it was built with), asks the caller's channel model
//               (one callback per transaction: attempts, delivery, ACK, duration), hands the
//               robot's preloaded ACK payload back to the gateway and queues the body for the
//               robot at its arrival time.  The caller applies the queued bodies to the robots
//               (dg_robot_receive) while it steps their physics, and loads each robot's next ACK
//               payload (dg_robot_load_ack) from a sensor sample taken at that instant.
//
// Calls made every tick take fixed-width integers only (the caller may pass them without ctypes
// argtypes).  Memory: every object lives in caller-owned, 8-byte aligned storage of dg_*_size() bytes
// (placement new; no heap, like the firmware).  Few calls per tick: dg_gw_sniff (the lockstep's
// view of a chunk of host bytes), dg_gw_feed, dg_gw_tick, and per robot and tick one
// dg_robot_receive and one dg_robot_load_ack.
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <new>

#include "auth_seam.h"
#include "daftc_protocol.h"
#include "fw_config.h"
#include "gateway.h"
#include "ports.h"
#include "radio_timing.h"
#include "radio_v2.h"
#include "robot.h"

using namespace daftc;
using namespace daftc::fw;

#define DG_EXPORT extern "C" __attribute__((visibility("default")))

namespace {

constexpr uint32_t ABI_VERSION = 2u;  // 2: the channel callback returns its answer packed
constexpr size_t IN_CAP = 1u << 16;      // host bytes per dg_gw_feed call
constexpr uint8_t MAX_ATTACHED = 32u;    // robots the radio can reach (the address space)
constexpr uint16_t MAX_DELIVERIES = 64u; // bodies queued for the robots in one dg_gw_tick
constexpr uint64_t SERIAL_BYTE_US = 10u;  // 1 Mbaud 8N1 (the gateway's rate, firmware/README.md)

// The channel model's answer for one transaction, packed in the callback's return value:
//   bits 0..4 attempts made (1..retries + 1), bit 5 the body reached the robot, bit 6 an ACK (with
//   the ACK payload) came back, bit 7 the RPD bit, bits 8..31 when the body arrived (us from the
//   transaction's start), bits 32..55 the radio time the transaction used (us).
// Arguments: robot index (-1: nobody listens on that address), body length, ACK payload length,
// retries (ARC), retry delay (ARD), data rate.
typedef int64_t (*ChannelFn)(int32_t robot, int32_t body_len, int32_t ack_len, int32_t retries,
                             int32_t retry_delay, int32_t data_rate);

struct NativeRobot {
    Robot robot;
    RobotAuth auth;  // the radio v2 seam: LEGACY (NullAuth) until dg_robot_set_key (auth_seam.h)
    uint8_t ack[RADIO_MAX_PAYLOAD];
    uint8_t ack_len;
    uint8_t channel;    // what its radio listens on (built in: fw_config.h)
    uint8_t data_rate;
    // ---- radio schedule v2 (radio_v2.h); the seam is `auth` above ----
    uint64_t group_end_us;  // when the last GROUP queued for this robot ends (gateway clock)
    uint64_t slot_us;       // its slot's start this tick (gateway clock), valid with uplink_due
    bool uplink_wanted;     // a GROUP gave it a slot; the UPLINK waits for the next sample
    bool uplink_due;        // uplink[] is sealed and goes out in its slot
    uint8_t uplink_len;
    uint8_t uplink[RADIO_MAX_PAYLOAD];
};

class SimClockPort : public Clock {
public:
    uint64_t now_us = 0u;
    uint32_t micros() override { return static_cast<uint32_t>(now_us); }
    uint32_t millis() override { return static_cast<uint32_t>(now_us / 1000u); }
};

class SimSerialPort : public SerialPort {
public:
    uint8_t in[IN_CAP];
    size_t in_len = 0u;
    size_t in_pos = 0u;
    uint8_t* out = nullptr;  // caller-owned
    size_t out_cap = 0u;
    size_t out_len = 0u;
    int32_t stats_off = -1;  // where the last LINK_STATS frame starts in out (-1: none)
    int32_t stats_extra_off = -1;  // an earlier LINK_STATS in out (an extra ESTOP tick's), if any
    int32_t stats_extra_len = 0;
    int32_t stats_len = 0;

    int16_t read() override {
        if (in_pos >= in_len) return -1;
        return in[in_pos++];
    }
    size_t write(const uint8_t* data, size_t len) override {
        if (len > out_cap - out_len) return 0u;  // whole frames or nothing
        // A frame's COBS code byte is >= 3 (version and msg_id are never 0), so data[2] is its id.
        if (len >= 3u && data[2] == MSG_LINK_STATS) {
            if (stats_off >= 0 && stats_extra_off < 0) {
                stats_extra_off = stats_off;
                stats_extra_len = stats_len;
            }
            stats_off = static_cast<int32_t>(out_len);
            stats_len = static_cast<int32_t>(len);
        }
        memcpy(out + out_len, data, len);
        out_len += len;
        return len;
    }
    uint16_t take_overruns() override { return 0u; }
};

struct Delivery {
    int32_t robot;
    int32_t arrival_us_lo;  // absolute simulated time, low and high 32 bits
    int32_t arrival_us_hi;
    int32_t len;
};

class SimRadioPort : public RadioPort {
public:
    SimClockPort* clock = nullptr;
    ChannelFn channel_fn = nullptr;
    RadioSettings settings = RadioSettings();
    bool configured = false;
    NativeRobot* robots[MAX_ATTACHED];
    uint8_t address[MAX_ATTACHED][5];
    uint8_t n_robots = 0u;
    Delivery* deliveries = nullptr;  // caller-owned, MAX_DELIVERIES
    uint8_t* bodies = nullptr;       // caller-owned, MAX_DELIVERIES * RADIO_MAX_PAYLOAD
    uint16_t n_deliveries = 0u;
    uint32_t lost_deliveries = 0u;   // queue full (never expected: a tick has <= 2 per robot)

    bool configure(const RadioSettings& s) override {
        settings = s;
        configured = true;
        return true;
    }

    void transact(const uint8_t* addr, const uint8_t* body, uint8_t len, uint32_t timeout_us,
                  const IdleHook* idle, RadioResult* out) override {
        (void)timeout_us;  // the modelled radio always ends: the channel model bounds it
        int32_t idx = -1;
        for (uint8_t i = 0; i < n_robots; ++i) {
            const NativeRobot* r = robots[i];
            if (memcmp(address[i], addr, 5u) == 0 && r->channel == settings.channel &&
                r->data_rate == settings.data_rate) {
                idx = i;
                break;
            }
        }
        const uint8_t ack_len = idx >= 0 ? robots[idx]->ack_len : 0u;
        const uint64_t ch = static_cast<uint64_t>(channel_fn(
            idx, len, ack_len, settings.retries, settings.retry_delay, settings.data_rate));
        const uint32_t attempts_made = static_cast<uint32_t>(ch & 0x1Fu);
        const bool delivered = ((ch >> 5) & 1u) != 0u;
        const bool ack_back = ((ch >> 6) & 1u) != 0u;
        const bool signal_ok = ((ch >> 7) & 1u) != 0u;
        uint32_t arrival = static_cast<uint32_t>((ch >> 8) & 0xFFFFFFu);
        const uint32_t duration = static_cast<uint32_t>((ch >> 32) & 0xFFFFFFu);
        const uint64_t start = clock->now_us;
        if (arrival > duration) arrival = duration;
        if (idx >= 0 && delivered) {
            if (n_deliveries < MAX_DELIVERIES) {
                Delivery& d = deliveries[n_deliveries];
                const uint64_t t = start + arrival;
                d.robot = idx;
                d.arrival_us_lo = static_cast<int32_t>(static_cast<uint32_t>(t & 0xFFFFFFFFu));
                d.arrival_us_hi = static_cast<int32_t>(static_cast<uint32_t>(t >> 32));
                d.len = len;
                memcpy(bodies + static_cast<size_t>(n_deliveries) * RADIO_MAX_PAYLOAD, body, len);
                ++n_deliveries;
            } else {
                ++lost_deliveries;
            }
        }
        // While the packet is on the air the gateway relays the previous ACK payload and drains
        // the serial line (its idle hook), then the transaction ends.
        clock->now_us = start + arrival;
        if (idle != nullptr) (*idle)();
        if (clock->now_us < start + duration) clock->now_us = start + duration;
        const bool acked = idx >= 0 && ack_back;
        out->acked = acked;
        out->timed_out = false;
        const uint32_t attempts = attempts_made < 1u ? 1u : attempts_made;
        out->arc = static_cast<uint8_t>(attempts - 1u > 15u ? 15u : attempts - 1u);
        out->rpd = signal_ok ? 1u : 0u;
        out->ack_len = 0u;
        if (acked && ack_len > 0u) {
            memcpy(out->ack, robots[idx]->ack, ack_len);
            out->ack_len = ack_len;
        }
    }

    // ---- radio schedule v2 -------------------------------------------------------------------
    // The radio's TX FIFO is busy until this time (a later broadcast's packets follow on).
    uint64_t busy_until_us = 0u;
    uint32_t v2_packets = 0u;      // GROUP packets put on air
    uint32_t v2_uplinks = 0u;      // UPLINKs put on air by the robots
    uint32_t v2_last_window_us = 0u;  // the last window's length (start to until), for tools

    bool listens(uint8_t i) const {
        return robots[i]->channel == settings.channel && robots[i]->data_rate == settings.data_rate;
    }

    // The n packets go on air back to back from the FIFO: one TX settling when the radio was
    // idle, then each packet's air time.  Every robot NAMED in a packet (the unit's robot byte:
    // the robots that act on it; a GROUP without a robot's unit changes nothing in its logic)
    // hears it through its own channel model (one attempt, no ACK) at the packet's end.
    bool broadcast(const uint8_t* addr, const uint8_t* const* bodies, const uint8_t* lens,
                   uint8_t n, const IdleHook* idle) override {
        (void)idle;
        if (!configured) return false;
        // The firmware's own model of a relay (radio_v2.h RELAY_US: decode, SPI, TX settling,
        // the packets on air): the batch's last packet ends RELAY_US after the relay starts, the
        // ones before it a packet's air time apart -- the times its window_us are counted from,
        // so the robots' slots are where the gateway listens.  A FIFO still sending the last
        // batch's packets delays these.
        const uint64_t now = clock->now_us;
        const uint32_t air_max = radio_air_us(settings.data_rate, v2::GROUP_MAX);
        uint64_t t = busy_until_us;
        for (uint8_t k = 0; k < n; ++k) {
            const uint8_t len = lens[k];
            const uint64_t planned = now + v2::RELAY_US - static_cast<uint64_t>(n - 1u - k) * air_max;
            t += radio_air_us(settings.data_rate, len);
            if (t < planned) t = planned;
            ++v2_packets;
            for (uint8_t off = v2::GROUP_HEADER; off + v2::UNIT_SIZE <= len; off += v2::UNIT_SIZE) {
                const uint8_t rid = bodies[k][off];
                for (uint8_t i = 0; i < n_robots; ++i) {
                    NativeRobot* r = robots[i];
                    if (r->robot.robot_id() != rid || !listens(i) ||
                        memcmp(address[i], addr, 4u) != 0) {
                        continue;
                    }
                    const uint64_t ch = static_cast<uint64_t>(channel_fn(
                        i, len, 0, 0, 0, settings.data_rate));
                    if (((ch >> 5) & 1u) == 0u) continue;  // lost on the way to this robot
                    if (n_deliveries >= MAX_DELIVERIES) {
                        ++lost_deliveries;
                        continue;
                    }
                    Delivery& d = deliveries[n_deliveries];
                    d.robot = i;
                    d.arrival_us_lo = static_cast<int32_t>(static_cast<uint32_t>(t & 0xFFFFFFFFu));
                    d.arrival_us_hi = static_cast<int32_t>(static_cast<uint32_t>(t >> 32));
                    d.len = len;
                    memcpy(bodies_buf() + static_cast<size_t>(n_deliveries) * RADIO_MAX_PAYLOAD,
                           bodies[k], len);
                    ++n_deliveries;
                    r->group_end_us = t;
                }
            }
        }
        busy_until_us = t;
        return true;
    }

    // The window: every robot with a sealed UPLINK sends it in its slot (its own timing, from
    // the GROUP it heard), through its own channel model (one attempt, no ACK); the gateway reads
    // each one when its air time ends (or later, if it was busy), in slot order.  A slot that
    // starts at or after until_us is not heard.
    void listen(const uint8_t* addr, uint32_t until_us, const IdleHook* idle,
                const PacketSink* sink) override {
        const uint64_t start = clock->now_us;
        const uint64_t until =
            start + static_cast<uint64_t>(static_cast<int64_t>(static_cast<int32_t>(
                        until_us - static_cast<uint32_t>(start))));
        v2_last_window_us = static_cast<uint32_t>(until > start ? until - start : 0u);
        uint8_t order[MAX_ATTACHED];
        uint8_t m = 0u;
        for (uint8_t i = 0; i < n_robots; ++i) {
            NativeRobot* r = robots[i];
            if (!r->uplink_due) continue;
            r->uplink_due = false;
            if (!listens(i) || memcmp(address[i], addr, 4u) != 0 || r->slot_us >= until) continue;
            uint8_t j = m++;
            while (j > 0u && robots[order[j - 1u]]->slot_us > r->slot_us) {
                order[j] = order[j - 1u];
                --j;
            }
            order[j] = i;
        }
        for (uint8_t j = 0; j < m; ++j) {
            NativeRobot* r = robots[order[j]];
            ++v2_uplinks;
            const uint64_t ch = static_cast<uint64_t>(channel_fn(
                order[j], r->uplink_len, 0, 0, 0, settings.data_rate));
            const uint64_t heard = r->slot_us + radio_air_us(settings.data_rate, r->uplink_len);
            if (heard > clock->now_us) clock->now_us = heard;
            if (((ch >> 5) & 1u) == 0u) continue;  // lost
            if (idle != nullptr) (*idle)();
            sink->fn(sink->ctx, r->uplink, r->uplink_len, static_cast<uint32_t>(clock->now_us));
        }
        if (clock->now_us < until) clock->now_us = until;
        if (busy_until_us < clock->now_us) busy_until_us = clock->now_us;
    }

    uint8_t* bodies_buf() { return bodies; }
};

struct NativeGateway {
    SimClockPort clock;
    SimSerialPort serial;
    SimRadioPort radio;
    Gateway gateway;
    bool deliveries_taken = true;   // the caller has the last dg_gw_tick's deliveries
    uint32_t batches_windowed = 0u; // v2_batches when the last window ran
    NativeGateway() : gateway(clock, serial, radio) {
        radio.clock = &clock;
    }
    // Deliveries accumulate from the feeds (a v2 batch relayed while the next one is read) and
    // the tick until the caller takes them at the tick's end.
    void start_deliveries() {
        if (deliveries_taken) {
            radio.n_deliveries = 0u;
            deliveries_taken = false;
        }
    }
};

// The caller takes the output of every call before the next one: each call starts empty.
void clear_out(NativeGateway* g) {
    g->serial.out_len = 0u;
    g->serial.stats_off = -1;
    g->serial.stats_extra_off = -1;
    g->serial.stats_extra_len = 0;
}

void fill_counters(const NativeGateway* g, uint32_t* out) {
    const GatewayCounters& c = g->gateway.counters();
    const DecoderCounters& d = g->gateway.decoder_counters();
    const uint32_t v[] = {
        c.ticks, c.telemetry, c.range_errors, c.wrong_direction, c.overruns, c.deferred,
        c.tick_overruns, c.expired, c.ack_errors, c.tx_dropped,
        d.frames, d.crc, d.cobs, d.oversize, d.truncated, d.bad_length, d.unknown_id, d.version,
        g->gateway.effective_retries(), g->gateway.effective_retry_delay(), g->gateway.tick_us(),
        g->gateway.worst_transaction_us(), g->gateway.team_size(), g->radio.lost_deliveries,
        c.v2_batches, c.v2_groups, c.v2_tx_failed, c.v2_ticks, c.v2_uplinks, c.v2_bad_uplinks,
        g->gateway.v2_mode() ? 1u : 0u, g->gateway.v2_slots(), g->radio.v2_packets,
        g->radio.v2_uplinks, g->radio.v2_last_window_us,
    };
    memcpy(out, v, sizeof v);
}

constexpr uint32_t N_COUNTERS = 35u;

// The lockstep's view of host bytes (a second decoder over the same bytes the gateway reads).
struct Sniffer {
    FrameDecoder dec;
};

}  // namespace

// ---- general ------------------------------------------------------------------------------------

DG_EXPORT uint32_t dg_abi_version(void) { return ABI_VERSION; }
DG_EXPORT uint32_t dg_schema_hash(void) { return SCHEMA_HASH; }
DG_EXPORT uint32_t dg_max_robots(void) { return GATEWAY_MAX_ROBOTS; }
DG_EXPORT uint32_t dg_max_deliveries(void) { return MAX_DELIVERIES; }
DG_EXPORT uint32_t dg_n_counters(void) { return N_COUNTERS; }
// The build-time settings this library was compiled with (fw_config.h), for the caller to check
// against protocol/definition.yaml: channel, data rate, tick, retries, retry delay, failsafe,
// max robots, address base as a little-endian u32.
DG_EXPORT void dg_build_settings(uint32_t* out) {
    out[0] = DAFTC_RF_CHANNEL;
    out[1] = DAFTC_RF_DATA_RATE;
    out[2] = DAFTC_TICK_US;
    out[3] = DAFTC_RF_RETRIES;
    out[4] = DAFTC_RF_RETRY_DELAY;
    out[5] = DAFTC_FAILSAFE_MS;
    out[6] = GATEWAY_MAX_ROBOTS;
    out[7] = static_cast<uint32_t>(DAFTC_ADDRESS_BASE0) |
             (static_cast<uint32_t>(DAFTC_ADDRESS_BASE1) << 8) |
             (static_cast<uint32_t>(DAFTC_ADDRESS_BASE2) << 16) |
             (static_cast<uint32_t>(DAFTC_ADDRESS_BASE3) << 24);
}

// ---- robot --------------------------------------------------------------------------------------

DG_EXPORT size_t dg_robot_size(void) { return sizeof(NativeRobot); }

DG_EXPORT void dg_robot_init(void* mem, uint32_t robot_id, uint32_t reset_status,
                             uint32_t failsafe_ms, uint32_t capabilities) {
    NativeRobot* r = new (mem) NativeRobot();
    r->robot.init(static_cast<uint8_t>(robot_id), static_cast<uint8_t>(reset_status),
                  static_cast<uint16_t>(failsafe_ms), static_cast<uint16_t>(capabilities));
    r->channel = DAFTC_RF_CHANNEL;
    r->data_rate = DAFTC_RF_DATA_RATE;
    Sensors s = Sensors();
    r->ack_len = r->robot.build_ack(s, r->ack, sizeof r->ack);  // READY: nothing received yet
}

// The radio channel the robot listens on (its build's DAFTC_RF_CHANNEL by default): a robot of a
// multi-gateway lab is built for its gateway's channel (sim_robot/multi.py).
DG_EXPORT void dg_robot_set_channel(void* mem, uint32_t channel) {
    static_cast<NativeRobot*>(mem)->channel = static_cast<uint8_t>(channel);
}

// The robot's outputs now: out[0] motors enabled, [1] duty_left, [2] duty_right, [3] status
// bits (TELEMETRY_STATUS_*), [4] millis() at which update() stops the motors (when enabled),
// [5] last applied seq.  Returns the RxKind of a receive, 0 otherwise.
static void robot_state(const NativeRobot* r, int32_t* out) {
    const Safety& s = r->robot.safety();
    out[0] = s.motors_enabled() ? 1 : 0;
    out[1] = s.duty_left();
    out[2] = s.duty_right();
    out[3] = s.status();
    out[4] = static_cast<int32_t>(s.stop_due_ms());
    out[5] = s.last_seq();
}

// A v2 GROUP body (radio_v2.h): Robot::on_group with the packet's end on the gateway's clock
// (the robot's micros() is modelled as the gateway's: only the slot's start depends on it).
static RxKind robot_group(NativeRobot* r, const uint8_t* body, uint8_t n, uint32_t now_ms) {
    const uint32_t end32 = static_cast<uint32_t>(r->group_end_us & 0xFFFFFFFFu);
    const GroupResult g = r->robot.on_group(body, n, now_ms, end32, r->auth);
    if (g.mine && g.has_slot) {
        r->slot_us = r->group_end_us + static_cast<uint32_t>(g.slot_us - end32);
        r->uplink_wanted = true;  // built from the sample the caller loads next
    }
    return g.kind;
}

static bool is_group(const uint8_t* body, uint32_t len) {
    return len > 0u && body[0] == v2::MSG_GROUP;
}

// The UPLINK for the slot a GROUP gave, from sample s (what the robot's loop does after its IMU
// read before the slot); false when none is wanted.
static bool robot_uplink(NativeRobot* r, const Sensors& s) {
    if (!r->uplink_wanted) return false;
    r->uplink_wanted = false;
    const uint8_t n = r->robot.build_uplink(s, r->auth, r->uplink, sizeof r->uplink);
    r->uplink_len = n;
    r->uplink_due = n > 0u;
    return true;
}

DG_EXPORT int32_t dg_robot_receive(void* mem, const uint8_t* body, uint32_t len, uint32_t now_ms,
                                   int32_t* state) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    const uint8_t n = len > RADIO_MAX_PAYLOAD ? static_cast<uint8_t>(RADIO_MAX_PAYLOAD)
                                              : static_cast<uint8_t>(len);
    if (!is_group(body, n) && !r->auth.v1_allowed(body, n)) {  // keyed: v1 COMMAND/ESTOP
        r->robot.count_v1_refused();                             // carry no tag: refused
        r->robot.update(now_ms);
        robot_state(r, state);
        return RX_BAD;
    }
    const RxKind k = is_group(body, n) ? robot_group(r, body, n, now_ms)
                                       : r->robot.on_radio(body, n, now_ms);
    robot_state(r, state);
    return k;
}

DG_EXPORT void dg_robot_update(void* mem, uint32_t now_ms, int32_t* state) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    r->robot.update(now_ms);
    robot_state(r, state);
}

// Builds the next ACK payload from a sensor sample: accel x y z, gyro x y z, encoders left and
// right (raw), battery code, imu_ok, sample millis().  Returns its length (0: none built).
DG_EXPORT uint32_t dg_robot_load_ack(void* mem, int32_t ax, int32_t ay, int32_t az, int32_t gx,
                                     int32_t gy, int32_t gz, int32_t enc_left, int32_t enc_right,
                                     uint32_t battery, uint32_t imu_ok, uint32_t sample_ms) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    Sensors s;
    s.accel[0] = static_cast<int16_t>(ax);
    s.accel[1] = static_cast<int16_t>(ay);
    s.accel[2] = static_cast<int16_t>(az);
    s.gyro[0] = static_cast<int16_t>(gx);
    s.gyro[1] = static_cast<int16_t>(gy);
    s.gyro[2] = static_cast<int16_t>(gz);
    s.imu_ok = imu_ok != 0u;
    s.encoder_left = static_cast<int16_t>(enc_left);
    s.encoder_right = static_cast<int16_t>(enc_right);
    s.battery = static_cast<uint8_t>(battery > 255u ? 255u : battery);
    s.sample_ms = sample_ms;
    if (robot_uplink(r, s)) return r->uplink_len;  // v2: this sample is the slot's UPLINK
    const uint8_t n = r->robot.build_ack(s, r->ack, sizeof r->ack);
    if (n > 0u) r->ack_len = n;  // a failed build keeps the previous payload queued
    return n;
}

// The sample a robot would send, from the emulator's layout: 8 little-endian int16 (accel x/y/z,
// gyro x/y/z, encoder left/right), the battery code (clipped to 255), IMU ok, the sample time.
static Sensors sample_sensors(const uint8_t* sample, uint32_t battery, uint32_t imu_ok,
                              uint32_t sample_ms) {
    int16_t v[8];
    for (uint8_t i = 0; i < 8u; ++i) {
        v[i] = static_cast<int16_t>(static_cast<uint16_t>(sample[2 * i]) |
                                    (static_cast<uint16_t>(sample[2 * i + 1]) << 8));
    }
    Sensors s;
    for (uint8_t i = 0; i < 3u; ++i) {
        s.accel[i] = v[i];
        s.gyro[i] = v[3 + i];
    }
    s.encoder_left = v[6];
    s.encoder_right = v[7];
    s.imu_ok = imu_ok != 0u;
    s.battery = static_cast<uint8_t>(battery > 255u ? 255u : battery);
    s.sample_ms = sample_ms;
    return s;
}

// dg_robot_receive then dg_robot_load_ack in one call (what the robot's loop does when a packet
// arrives: Robot::on_radio, then the next ACK payload from the sample).  sample: 8 int16,
// little-endian: accel x y z, gyro x y z, encoder left, right.  Returns the RxKind.
DG_EXPORT int32_t dg_robot_rx_ack(void* mem, const uint8_t* body, uint32_t len, uint32_t now_ms,
                                  const uint8_t* sample, uint32_t battery, uint32_t imu_ok,
                                  uint32_t sample_ms, int32_t* state) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    const uint8_t n = len > RADIO_MAX_PAYLOAD ? static_cast<uint8_t>(RADIO_MAX_PAYLOAD)
                                              : static_cast<uint8_t>(len);
    const bool group = is_group(body, n);
    RxKind k = RX_BAD;
    if (group) {
        k = robot_group(r, body, n, now_ms);
    } else if (r->auth.v1_allowed(body, n)) {
        k = r->robot.on_radio(body, n, now_ms);
    } else {  // keyed: a v1 COMMAND/ESTOP carries no tag (counted in dg_robot_auth_counters)
        r->robot.count_v1_refused();  // and in the UPLINK's auth_failures
        r->robot.update(now_ms);
    }
    const Sensors s = sample_sensors(sample, battery, imu_ok, sample_ms);
    if (!robot_uplink(r, s) && !group) {  // v1: the next ACK payload (a GROUP leaves it queued)
        const uint8_t a = r->robot.build_ack(s, r->ack, sizeof r->ack);
        if (a > 0u) r->ack_len = a;
    }
    robot_state(r, state);
    return k;
}

// The ACK payload queued now (copied into out, RADIO_MAX_PAYLOAD bytes); returns its length.
DG_EXPORT uint32_t dg_robot_ack(const void* mem, uint8_t* out) {
    const NativeRobot* r = static_cast<const NativeRobot*>(mem);
    memcpy(out, r->ack, r->ack_len);
    return r->ack_len;
}

// RobotCounters: rx, bad, stale.
DG_EXPORT void dg_robot_counters(const void* mem, uint32_t* out) {
    const NativeRobot* r = static_cast<const NativeRobot*>(mem);
    out[0] = r->robot.counters().rx;
    out[1] = r->robot.counters().bad;
    out[2] = r->robot.counters().stale;
}

// Makes the robot AUTHENTICATED (docs/security.md): v2 units open with AES-128-CMAC under key16
// (16 bytes, copied into the endpoint; the caller's buffer may be wiped after), its robot -> host
// counter starts at tx_next and its window at rx_next (the emulator has no EEPROM: the key file
// and the host's saved counters stand in for it), and v1 COMMAND/ESTOP bodies are refused.
// key16 == NULL: back to LEGACY (NullAuth, NOT secure).
DG_EXPORT void dg_robot_set_key(void* mem, const uint8_t* key16, uint32_t tx_next,
                                uint32_t rx_next) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    r->auth.endpoint().begin(key16, r->robot.robot_id(), AUTH_ROLE_ROBOT, tx_next, rx_next);
    r->auth.set_keyed(key16 != nullptr);
}

// A radio v2 GROUP body reaches the robot (its broadcast pipe) at now_ms / end_us: Robot::on_group
// through the robot's seam.  out[0..5] as robot_state; out[6] mine, [7] has_slot, [8] slot_us.
// Returns the RxKind.  (The emulator's own v2 radio model may dispatch GROUP bodies elsewhere;
// this entry is the direct one, for the rogue transmitter and the tests.)
DG_EXPORT int32_t dg_robot_group(void* mem, const uint8_t* body, uint32_t len, uint32_t now_ms,
                                 uint32_t end_us, int32_t* out) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    const uint8_t n = len > RADIO_MAX_PAYLOAD ? static_cast<uint8_t>(RADIO_MAX_PAYLOAD)
                                              : static_cast<uint8_t>(len);
    const GroupResult g = r->robot.on_group(body, n, now_ms, end_us, r->auth);
    robot_state(r, out);
    out[6] = g.mine ? 1 : 0;
    out[7] = g.has_slot ? 1 : 0;
    out[8] = static_cast<int32_t>(g.slot_us);
    return g.kind;
}

// The robot's UPLINK for its slot (TELEMETRY sealed by its seam) into out (RADIO_MAX_PAYLOAD
// bytes), from the sample it would send (same layout as dg_robot_rx_ack's).  Returns its length.
DG_EXPORT uint32_t dg_robot_uplink(void* mem, const uint8_t* sample, uint32_t battery,
                                   uint32_t imu_ok, uint32_t sample_ms, uint8_t* out) {
    NativeRobot* r = static_cast<NativeRobot*>(mem);
    const Sensors s = sample_sensors(sample, battery, imu_ok, sample_ms);
    return r->robot.build_uplink(s, r->auth, out, RADIO_MAX_PAYLOAD);
}

// The robot's authentication counters: [0] sealed, [1] opened, [2] too_short, [3] bad_tag,
// [4] replayed, [5] unreserved, [6] no_key, [7] seal_failed (AuthCounters), [8] v1 bodies
// refused, [9] seam calls refused (robot/direction not its own), [10] keyed,
// [11] RobotCounters.auth_refused.
DG_EXPORT void dg_robot_auth_counters(const void* mem, uint32_t* out) {
    const NativeRobot* r = static_cast<const NativeRobot*>(mem);
    const AuthCounters& c = r->auth.endpoint().counters();
    out[0] = c.sealed;
    out[1] = c.opened;
    out[2] = c.too_short;
    out[3] = c.bad_tag;
    out[4] = c.replayed;
    out[5] = c.unreserved;
    out[6] = c.no_key;
    out[7] = c.seal_failed;
    out[8] = r->auth.v1_refused();
    out[9] = r->auth.seam_refused();
    out[10] = r->auth.keyed() ? 1u : 0u;
    out[11] = r->robot.counters().auth_refused;
}

// ---- gateway ------------------------------------------------------------------------------------

DG_EXPORT size_t dg_gw_size(void) { return sizeof(NativeGateway); }

// out_buf: out_cap bytes the gateway's serial output goes to (the caller empties it after every
// feed and tick); deliveries: MAX_DELIVERIES * 4 int32; bodies: MAX_DELIVERIES * 32 bytes.
DG_EXPORT void dg_gw_init(void* mem, ChannelFn channel, uint32_t extra_caps, uint8_t* out_buf,
                          size_t out_cap, int32_t* deliveries, uint8_t* bodies) {
    NativeGateway* g = new (mem) NativeGateway();
    g->radio.channel_fn = channel;
    g->radio.deliveries = reinterpret_cast<Delivery*>(deliveries);
    g->radio.bodies = bodies;
    g->serial.out = out_buf;
    g->serial.out_cap = out_cap;
    g->gateway.set_extra_capabilities(static_cast<uint16_t>(extra_caps));
}

// Boots the gateway at simulated time now_us (sends READY).
DG_EXPORT size_t dg_gw_begin(void* mem, uint64_t now_us) {
    NativeGateway* g = static_cast<NativeGateway*>(mem);
    clear_out(g);
    g->clock.now_us = now_us;
    g->batches_windowed = 0u;  // begin() restarts the gateway's counters
    g->gateway.begin();
    return g->serial.out_len;
}

// Puts a robot within the radio's reach on address[5] (the address it listens on).
DG_EXPORT int32_t dg_gw_attach(void* mem, void* robot, const uint8_t* address) {
    NativeGateway* g = static_cast<NativeGateway*>(mem);
    SimRadioPort& r = g->radio;
    if (r.n_robots >= MAX_ATTACHED) return -1;
    r.robots[r.n_robots] = static_cast<NativeRobot*>(robot);
    memcpy(r.address[r.n_robots], address, 5u);
    return r.n_robots++;
}

// The caller emptied the output buffer (dg_gw_begin, _feed and _tick also start with an empty one:
// the caller takes each call's output before the next).
DG_EXPORT void dg_gw_out_taken(void* mem) { clear_out(static_cast<NativeGateway*>(mem)); }

// Hands host bytes to the gateway at simulated time now_us (never earlier than the clock) and
// serves them without running a tick; returns the bytes of serial output now waiting.
DG_EXPORT uint32_t dg_gw_feed(void* mem, const uint8_t* data, uint32_t len, uint64_t now_us) {
    NativeGateway* g = static_cast<NativeGateway*>(mem);
    clear_out(g);
    g->start_deliveries();
    if (now_us > g->clock.now_us) g->clock.now_us = now_us;
    // v2: the host's bytes take the serial line's time (a batch is relayed when its last byte
    // is in, as on the board: a tick's batches reach the radio SERIAL_BYTE_US per byte apart).
    // v1 keeps its instantaneous line (its tick is paced by the gateway's own clock).  The line
    // time counts from the caller's now_us, not from a clock that earlier bytes advanced: a
    // lockstep host's resends within one tick do not push the gateway's time ahead.
    const uint64_t line_start = now_us;
    size_t pos = 0u;
    while (pos < len) {
        size_t n = len - pos;
        if (n > IN_CAP) n = IN_CAP;
        memcpy(g->serial.in, data + pos, n);
        g->serial.in_len = n;
        g->serial.in_pos = 0u;
        // A CONFIG stops the draining until it is applied: serve until every byte is read and
        // the last CONFIG applied (each pass consumes at least one frame or applies one CONFIG).
        for (uint32_t guard = 0; guard < 2u * IN_CAP + 2u; ++guard) {
            const size_t before = g->serial.in_pos;
            g->gateway.serve_serial();
            if (g->serial.in_pos == before && g->serial.in_pos < g->serial.in_len) {
                // v2: a COMMAND_BATCH waits for poll() to relay it (the serial line is not read
                // meanwhile); the board's loop does that at once, so does this one
                const uint64_t at = line_start + (pos + g->serial.in_pos) * SERIAL_BYTE_US;
                if (at > g->clock.now_us) g->clock.now_us = at;
                g->gateway.poll();
            }
            if (g->serial.in_pos >= g->serial.in_len && g->serial.in_pos == before) break;
        }
        pos += n;
    }
    g->serial.in_len = 0u;
    g->serial.in_pos = 0u;
    g->gateway.serve_serial();  // applies a CONFIG that ended the input
    // The line's time is taken only for a COMMAND_BATCH that ended the input (it is relayed when
    // its last byte is in); other bytes keep the instantaneous line of v1.  Before, every chunk
    // took line time while v2 was on, so a new host session's HELLO (or a lone delimiter) moved
    // the clock before its CONFIG restarted the v1 schedule: that schedule sat off the lockstep's
    // tick boundaries, its second tick never ran, and a second host session on one emulator lost
    // its link after its v1 warm-up.
    if (g->gateway.v2_mode() && g->gateway.v2_batch_pending()) {
        const uint64_t at = line_start + static_cast<uint64_t>(len) * SERIAL_BYTE_US;
        if (at > g->clock.now_us) g->clock.now_us = at;
    }
    return static_cast<uint32_t>(g->serial.out_len);
}

// Runs the gateway's loop at simulated time now_us until the tick due then has run (and an extra
// ESTOP tick before it, if one is waiting).  info[0] = serial output bytes waiting, [1] offset of
// the last LINK_STATS frame in it (-1: none), [2] radio ticks run, [3..4] the clock after the
// tick (low, high 32 bits of us), [5..6] offset and length of the first LINK_STATS when the loop
// ran two ticks (an ESTOP's extra tick, then the regular one), else -1, 0.  Returns the bodies
// queued for the robots (see dg_gw_init).
DG_EXPORT int32_t dg_gw_tick(void* mem, uint64_t now_us, int32_t* info) {
    NativeGateway* g = static_cast<NativeGateway*>(mem);
    clear_out(g);
    if (now_us > g->clock.now_us) g->clock.now_us = now_us;
    g->start_deliveries();
    int32_t ran = 0;
    for (uint32_t k = 0; k < 4u; ++k) {
        const uint32_t before = g->gateway.counters().ticks;
        g->gateway.poll();
        if (g->gateway.counters().ticks == before) break;
        ++ran;
    }
    info[0] = static_cast<int32_t>(g->serial.out_len);
    info[1] = g->serial.stats_off;
    info[2] = ran;
    info[3] = static_cast<int32_t>(static_cast<uint32_t>(g->clock.now_us & 0xFFFFFFFFu));
    info[4] = static_cast<int32_t>(static_cast<uint32_t>(g->clock.now_us >> 32));
    info[5] = g->serial.stats_extra_off;
    info[6] = g->serial.stats_extra_len;
    g->deliveries_taken = true;
    return g->radio.n_deliveries;
}

// Radio schedule v2: runs the telemetry window of the batches relayed since the last window (the
// robots have had their GROUP bodies and loaded their UPLINKs meanwhile: dg_robot_rx_ack): the
// clock goes to the window's start, the gateway listens through its slots and relays every
// UPLINK heard as TELEMETRY_V2, then writes the tick's LINK_STATS.  info as dg_gw_tick's
// ([2] = windows run, 0 or 1).  Returns 0 (no body goes to the robots in a window).
DG_EXPORT int32_t dg_gw_window(void* mem, int32_t* info) {
    NativeGateway* g = static_cast<NativeGateway*>(mem);
    clear_out(g);
    int32_t ran = 0;
    const GatewayCounters& c = g->gateway.counters();
    if (g->gateway.v2_mode() && c.v2_batches != g->batches_windowed) {
        g->batches_windowed = c.v2_batches;
        const uint32_t now32 = static_cast<uint32_t>(g->clock.now_us & 0xFFFFFFFFu);
        const int32_t wait = static_cast<int32_t>(g->gateway.v2_tick().window_start_us() - now32);
        if (wait > 0) g->clock.now_us += static_cast<uint32_t>(wait);
        const uint32_t before = c.v2_ticks;
        for (uint32_t k = 0; k < 4u && c.v2_ticks == before; ++k) g->gateway.poll();
        ran = c.v2_ticks != before ? 1 : 0;
    }
    info[0] = static_cast<int32_t>(g->serial.out_len);
    info[1] = g->serial.stats_off;
    info[2] = ran;
    info[3] = static_cast<int32_t>(static_cast<uint32_t>(g->clock.now_us & 0xFFFFFFFFu));
    info[4] = static_cast<int32_t>(static_cast<uint32_t>(g->clock.now_us >> 32));
    info[5] = g->serial.stats_extra_off;
    info[6] = g->serial.stats_extra_len;
    return 0;
}

// The slot of each robot in the current v2 tick: out[k] = robot of slot k (0xFF: none) for the
// v2_slots() slots, then the window's start (low 32 bits of us) in out32; returns the slots.
DG_EXPORT uint32_t dg_gw_v2_slots(const void* mem, uint8_t* out, uint32_t* window_start) {
    const Gateway& gw = static_cast<const NativeGateway*>(mem)->gateway;
    const uint8_t n = gw.v2_slots();
    for (uint8_t k = 0; k < n; ++k) out[k] = gw.v2_tick().slot_robot(k);
    *window_start = gw.v2_tick().window_start_us();
    return n;
}

DG_EXPORT uint32_t dg_gw_tick_us(const void* mem) {
    return static_cast<const NativeGateway*>(mem)->gateway.tick_us();
}

// The team: out[i] = robot address of slot i; returns the team size.
DG_EXPORT uint32_t dg_gw_team(const void* mem, uint8_t* out) {
    const Gateway& gw = static_cast<const NativeGateway*>(mem)->gateway;
    const uint8_t n = gw.team_size();
    for (uint8_t i = 0; i < n; ++i) out[i] = gw.slot(i)->robot;
    return n;
}

// One robot's slot: sent, acked, retries, lost, state bits; returns 0 if it is not in the team.
DG_EXPORT int32_t dg_gw_slot(const void* mem, uint32_t robot, uint32_t* out) {
    const Gateway& gw = static_cast<const NativeGateway*>(mem)->gateway;
    const Slot* s = gw.slot_for_robot(static_cast<uint8_t>(robot));
    if (s == nullptr) return 0;
    out[0] = s->sent;
    out[1] = s->acked;
    out[2] = s->retries;
    out[3] = s->lost;
    out[4] = s->state;
    return 1;
}

// The gateway's counters, N_COUNTERS values (names in sim_robot/native.py).
DG_EXPORT void dg_gw_counters(const void* mem, uint32_t* out) {
    fill_counters(static_cast<const NativeGateway*>(mem), out);
}

// n frames of message msg_id, each with a payload of payload_len bytes (payloads back to back),
// encoded into out (cap bytes) with the firmware's encoder; returns the bytes written (0 if they
// do not fit or a payload is too long).
DG_EXPORT uint32_t dg_encode_frames(uint32_t msg_id, const uint8_t* payloads, uint32_t payload_len,
                                    uint32_t n, uint8_t* out, uint32_t cap) {
    size_t total = 0u;
    for (uint32_t i = 0; i < n; ++i) {
        size_t written = 0u;
        if (frame_encode(static_cast<uint8_t>(msg_id), payloads + i * payload_len, payload_len,
                         out + total, cap - total, &written) != STATUS_OK) {
            return 0u;
        }
        total += written;
    }
    return static_cast<uint32_t>(total);
}

// ---- the lockstep's view of the host's frames ---------------------------------------------------

DG_EXPORT size_t dg_sniffer_size(void) { return sizeof(Sniffer); }
DG_EXPORT void dg_sniffer_init(void* mem) {
    Sniffer* s = new (mem) Sniffer();
    frame_decoder_init(&s->dec);
}

// Decodes host bytes as the gateway will (the same decoder) and reports every good frame:
// events[4k..4k+3] = offset just past the frame in data, msg id, robot (COMMAND, else -1), seq
// (COMMAND, else -1); a COMMAND whose fields are out of range reports robot -1.  Returns the
// number of events (at most max_events; the rest of data is then not looked at: *used says how
// far it got).
DG_EXPORT int32_t dg_sniff(void* mem, const uint8_t* data, uint32_t len, int32_t* events,
                           int32_t max_events, uint32_t* used) {
    Sniffer* s = static_cast<Sniffer*>(mem);
    int32_t n = 0;
    uint32_t i = 0u;
    for (; i < len && n < max_events; ++i) {
        uint8_t id = 0u;
        const uint8_t* payload = nullptr;
        size_t plen = 0u;
        if (frame_decoder_push(&s->dec, data[i], &id, &payload, &plen) != STATUS_OK) continue;
        int32_t* e = events + 4 * n;
        e[0] = static_cast<int32_t>(i + 1u);
        e[1] = id;
        e[2] = -1;
        e[3] = -1;
        if (id == MSG_COMMAND) {
            Command c;
            if (command_decode(payload, plen, &c) == STATUS_OK) {
                e[2] = c.robot;
                e[3] = c.seq;
            }
        } else if (id == MSG_COMMAND_BATCH && plen == COMMAND_BATCH_PAYLOAD_SIZE) {
            // v2: e[2] = the mask of the robots of its valid used units (a bad unit refuses the
            // whole frame at the gateway: -1), e[3] = its batch flags
            // (bit 31 = robot 31: the caller reads it unsigned), e[3] = its batch flags | the
            // first used unit's ctr_lo << 8 | that unit's robot << 24 (the lockstep's copy check)
            uint32_t mask = 0u;
            int32_t first = -1;
            bool ok = (payload[0] & static_cast<uint8_t>(~v2::BATCH_FIRST)) == 0u;
            for (uint8_t j = 0; ok && j < v2::BATCH_UNITS; ++j) {
                const uint8_t* u = payload + 1u + j * v2::UNIT_SIZE;
                if (u[0] == v2::NO_ROBOT) continue;
                v2::CommandUnit cu;
                if (v2::unit_decode(u, &cu) != STATUS_OK) {
                    ok = false;
                } else {
                    mask |= static_cast<uint32_t>(1u) << cu.robot;
                    if (first < 0) {
                        first = static_cast<int32_t>((static_cast<uint32_t>(cu.ctr_lo) << 8) |
                                                     (static_cast<uint32_t>(cu.robot) << 24));
                    }
                }
            }
            e[2] = ok && mask != 0u ? static_cast<int32_t>(mask) : -1;
            e[3] = (first < 0 ? 0 : first) | payload[0];
        }
        ++n;
    }
    *used = static_cast<uint32_t>(i);
    return n;
}
