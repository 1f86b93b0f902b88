// radio_v2.cpp: see radio_v2.h.
#include "radio_v2.h"

#include "radio_timing.h"
#include "seq.h"

namespace daftc {
namespace fw {
namespace v2 {

static void put16(uint8_t* p, uint16_t v) {
    p[0] = static_cast<uint8_t>(v & 0xFFu);
    p[1] = static_cast<uint8_t>(v >> 8);
}

static uint16_t get16(const uint8_t* p) {
    return static_cast<uint16_t>(p[0] | (static_cast<uint16_t>(p[1]) << 8));
}

static void copy(uint8_t* dst, const uint8_t* src, uint8_t n) {
    for (uint8_t i = 0; i < n; ++i) dst[i] = src[i];
}

Status unit_decode(const uint8_t* in, CommandUnit* out) {
    if (in == nullptr || out == nullptr) return STATUS_ERR_BUFFER;
    CommandUnit u;
    u.robot = in[0];
    u.duty_left = static_cast<int16_t>(get16(in + 1));
    u.duty_right = static_cast<int16_t>(get16(in + 3));
    u.flags = in[5];
    u.expiry_ms = get16(in + 6);
    u.ctr_lo = get16(in + 8);
    copy(u.tag, in + 10, 4u);
    if (u.robot > 31u) return STATUS_ERR_RANGE;
    if (u.duty_left < -255 || u.duty_left > 255) return STATUS_ERR_RANGE;
    if (u.duty_right < -255 || u.duty_right > 255) return STATUS_ERR_RANGE;
    if ((u.flags & static_cast<uint8_t>(~COMMAND_FLAGS_MASK)) != 0u) return STATUS_ERR_RANGE;
    if (u.expiry_ms < 1u || u.expiry_ms > 1000u) return STATUS_ERR_RANGE;
    *out = u;
    return STATUS_OK;
}

void unit_encode(const CommandUnit& u, uint8_t* out) {
    out[0] = u.robot;
    put16(out + 1, static_cast<uint16_t>(u.duty_left));
    put16(out + 3, static_cast<uint16_t>(u.duty_right));
    out[5] = u.flags;
    put16(out + 6, u.expiry_ms);
    put16(out + 8, u.ctr_lo);
    copy(out + 10, u.tag, 4u);
}

// ---- NullAuth: NOT SECURE (see radio_v2.h) ---------------------------------------------------

uint8_t NullAuth::seal(uint8_t robot, uint8_t dir, uint8_t* unit, uint8_t len, uint8_t cap) {
    (void)robot;
    (void)dir;
    if (unit == nullptr || static_cast<uint16_t>(len) + AUTH_TRAILER > cap) return 0u;
    ++up_ctr_;
    put16(unit + len, static_cast<uint16_t>(up_ctr_ & 0xFFFFu));
    for (uint8_t i = 0; i < 4u; ++i) unit[len + 2u + i] = 0u;
    return static_cast<uint8_t>(len + AUTH_TRAILER);
}

uint8_t NullAuth::open(uint8_t robot, uint8_t dir, const uint8_t* unit, uint8_t len,
                       uint32_t* ctr) {
    (void)robot;
    (void)dir;
    if (unit == nullptr || len < AUTH_TRAILER) return AUTH_BAD_LEN;
    const uint8_t* t = unit + len - AUTH_TRAILER;
    for (uint8_t i = 2u; i < AUTH_TRAILER; ++i) {
        if (t[i] != 0u) return AUTH_BAD_TAG;
    }
    const uint16_t lo = get16(t);
    if (have_down_ && !seq_newer(lo, static_cast<uint16_t>(last_down_ & 0xFFFFu))) return AUTH_REPLAY;
    // extend: the newer rule moved ctr_lo forward by 1..32767 (carry into the high half on wrap)
    uint32_t c = (last_down_ & 0xFFFF0000u) | lo;
    if (have_down_ && c <= last_down_) c += 0x10000u;
    last_down_ = c;
    have_down_ = true;
    if (ctr != nullptr) *ctr = c;
    return AUTH_OK;
}

// ---- GROUP ---------------------------------------------------------------------------------------

uint8_t group_pack(const uint8_t* units, uint8_t n, uint8_t slot0, uint16_t window_us,
                   uint8_t* out) {
    if (units == nullptr || out == nullptr || n < 1u || n > UNITS_PER_GROUP) return 0u;
    out[0] = MSG_GROUP;
    put16(out + 1, window_us);
    out[3] = slot0;
    copy(out + GROUP_HEADER, units, static_cast<uint8_t>(n * UNIT_SIZE));
    return static_cast<uint8_t>(GROUP_HEADER + n * UNIT_SIZE);
}

Status group_find(const uint8_t* body, uint8_t len, uint8_t robot, GroupEntry* out) {
    if (body == nullptr || out == nullptr) return STATUS_ERR_BUFFER;
    if (len == 0u) return STATUS_ERR_LENGTH;
    if (body[0] != MSG_GROUP) return STATUS_ERR_UNKNOWN_ID;
    if (len != GROUP_HEADER + UNIT_SIZE && len != GROUP_MAX) return STATUS_ERR_LENGTH;
    const uint8_t n = static_cast<uint8_t>((len - GROUP_HEADER) / UNIT_SIZE);
    for (uint8_t j = 0; j < n; ++j) {
        const uint8_t off = static_cast<uint8_t>(GROUP_HEADER + j * UNIT_SIZE);
        if (body[off] != robot) continue;
        CommandUnit u;
        const Status st = unit_decode(body + off, &u);
        if (st != STATUS_OK) return st;
        out->unit = u;
        const uint8_t slot0 = body[3];
        out->slot = slot0 == NO_SLOT ? NO_SLOT : static_cast<uint8_t>(slot0 + j);
        out->window_us = get16(body + 1);
        out->offset = off;
        return STATUS_OK;
    }
    return STATUS_NEED_MORE;
}

// ---- UPLINK -------------------------------------------------------------------------------------

uint8_t uplink_pack(uint8_t robot, const uint8_t* telemetry_body, uint8_t body_len,
                    uint8_t auth_failures, AuthSeam& auth, uint8_t* out, uint8_t cap) {
    if (telemetry_body == nullptr || out == nullptr || cap < UPLINK_SIZE) return 0u;
    if (body_len != TELEMETRY_RADIO_BODY_SIZE || telemetry_body[0] != MSG_TELEMETRY) return 0u;
    out[0] = MSG_UPLINK;
    out[1] = robot;
    copy(out + 2, telemetry_body + 1, TELEMETRY_FIELDS);
    out[2u + TELEMETRY_FIELDS] = auth_failures;
    const uint8_t n = auth.seal(robot, AUTH_DIR_UP, out + 1, UPLINK_COVERED,
                                static_cast<uint8_t>(cap - 1u));
    if (n != UPLINK_COVERED + AUTH_TRAILER) return 0u;
    return UPLINK_SIZE;
}

Status uplink_to_serial(const uint8_t* body, uint8_t len, uint8_t expected_robot,
                        uint8_t* payload, uint8_t cap) {
    if (body == nullptr || payload == nullptr || cap < TELEMETRY_V2_PAYLOAD) return STATUS_ERR_BUFFER;
    if (len == 0u) return STATUS_ERR_LENGTH;
    if (body[0] != MSG_UPLINK) return STATUS_ERR_UNKNOWN_ID;
    if (len != UPLINK_SIZE) return STATUS_ERR_LENGTH;
    if (body[1] != expected_robot) return STATUS_ERR_RANGE;  // not the slot's robot
    // the telemetry fields' own ranges, through the generated codec
    uint8_t tb[TELEMETRY_RADIO_BODY_SIZE];
    tb[0] = MSG_TELEMETRY;
    copy(tb + 1, body + 2, TELEMETRY_FIELDS);
    Telemetry t;
    const Status st = telemetry_radio_decode(tb, sizeof tb, &t);
    if (st != STATUS_OK) return st;
    copy(payload, body + 1, TELEMETRY_V2_PAYLOAD);
    return STATUS_OK;
}

namespace {
// COBS for frames under 254 raw bytes, written as the bytes come (no raw buffer).
struct CobsOut {
    uint8_t* code_at;
    uint8_t* o;
    uint8_t code;
    explicit CobsOut(uint8_t* out) : code_at(out), o(out + 1), code(1u) {}
    void put(uint8_t b) {
        if (b == 0u) {
            *code_at = code;
            code_at = o++;
            code = 1u;
        } else {
            *o++ = b;
            ++code;
        }
    }
    uint8_t* finish() {  // the last block's code and the delimiter; returns the end
        *code_at = code;
        *o++ = FRAME_DELIMITER;
        return o;
    }
};
}  // namespace

uint8_t uplink_frame(const uint8_t* body, uint8_t len, uint8_t expected_robot, uint8_t* out,
                     uint8_t cap, Status* why) {
    Status st = STATUS_OK;
    if (body == nullptr || out == nullptr || cap < UPLINK_FRAME_MAX) {
        st = STATUS_ERR_BUFFER;
    } else if (len == 0u) {
        st = STATUS_ERR_LENGTH;
    } else if (body[0] != MSG_UPLINK) {
        st = STATUS_ERR_UNKNOWN_ID;
    } else if (len != UPLINK_SIZE) {
        st = STATUS_ERR_LENGTH;
    } else if (body[1] != expected_robot) {
        st = STATUS_ERR_RANGE;
    } else if ((body[1u + TELEMETRY_FIELDS] & static_cast<uint8_t>(~TELEMETRY_STATUS_MASK)) != 0u) {
        // the only TELEMETRY radio field with a range (telemetry_radio_decode's check; the
        // host test v2_uplink_frame_matches_the_codec holds the two together)
        st = STATUS_ERR_RANGE;
    }
    if (why != nullptr) *why = st;
    if (st != STATUS_OK) return 0u;
    // raw frame = version | id | the 31 bytes after the UPLINK's id | crc (high byte first),
    // COBS-encoded as it is produced (34 raw bytes: one block per zero, never a 254-byte block)
    static_assert(TELEMETRY_V2_PAYLOAD + FRAME_OVERHEAD < 254u, "no 254-byte COBS block");
    CobsOut c(out);
    c.put(PROTOCOL_VERSION);
    c.put(MSG_TELEMETRY_V2);
    uint16_t crc = detail::crc16_update(detail::crc16_update(CRC16_INIT, PROTOCOL_VERSION),
                                        MSG_TELEMETRY_V2);
    const uint8_t* src = body + 1;
    for (uint8_t i = 0; i < TELEMETRY_V2_PAYLOAD; ++i) {
        const uint8_t v = src[i];
        crc = detail::crc16_update(crc, v);
        c.put(v);
    }
    c.put(static_cast<uint8_t>(crc >> 8));
    c.put(static_cast<uint8_t>(crc & 0xFFu));
    uint8_t* o = c.finish();
    return static_cast<uint8_t>(o - out);
}

// ---- plan ---------------------------------------------------------------------------------------

TickPlan plan_tick(uint8_t robots, uint8_t data_rate, uint32_t tick_us) {
    TickPlan p;
    p.robots = robots;
    p.batches = static_cast<uint8_t>((robots + BATCH_UNITS - 1u) / BATCH_UNITS);
    p.packets = static_cast<uint8_t>((robots + UNITS_PER_GROUP - 1u) / UNITS_PER_GROUP);
    p.group_air_us = robots == 0u ? 0u
                                  : RADIO_SETTLE_US + static_cast<uint32_t>(p.packets) *
                                                          radio_air_us(data_rate, GROUP_MAX);
    // the batches after the first arrive one frame time apart; the last is relayed RELAY_US later
    p.command_phase_us =
        robots == 0u ? 0u : static_cast<uint32_t>(p.batches - 1u) * BATCH_FRAME_US + RELAY_US;
    if (robots != 0u && p.command_phase_us < ROBOT_PREP_US) p.command_phase_us = ROBOT_PREP_US;
    const uint32_t fixed = p.command_phase_us + TICK_RESERVE_US;
    uint32_t room = tick_us > fixed ? (tick_us - fixed) / SLOT_US : 0u;
    if (room > robots) room = robots;
    if (room < robots) room &= ~1u;  // slots rotate by GROUP packet (pairs)
    p.slots = static_cast<uint8_t>(room);
    p.telemetry_us = static_cast<uint32_t>(p.slots) * SLOT_US;
    p.used_us = p.command_phase_us + p.telemetry_us + TICK_RESERVE_US;
    return p;
}

uint8_t packet_slot0(uint8_t p, uint8_t packets, uint8_t rot, uint8_t slots) {
    if (packets == 0u || p >= packets) return NO_SLOT;
    // (p + packets - rot % packets) % packets, with one division: the sum is < 2 * packets
    uint16_t k = static_cast<uint16_t>(p + packets - (rot % packets));
    if (k >= packets) k = static_cast<uint16_t>(k - packets);
    const uint16_t s = static_cast<uint16_t>(k) * UNITS_PER_GROUP;
    return s < slots ? static_cast<uint8_t>(s) : NO_SLOT;
}

// ---- TickAssembler ------------------------------------------------------------------------------

TickAssembler::TickAssembler()
    : group_air_us_(static_cast<uint16_t>(radio_air_us(DATA_RATE_RATE_2MBPS, GROUP_MAX))),
      rot_(0u) {
    reset(0u, 0u, 0u);
}

void TickAssembler::reset(uint32_t now_us, uint8_t robots, uint8_t slots) {
    robots_ = robots;
    slots_ = slots;
    units_ = 0u;
    packets_ = 0u;
    for (uint8_t i = 0; i < MAX_SLOTS; ++i) slot_robot_[i] = NO_ROBOT;
    const uint8_t batches = static_cast<uint8_t>((robots + BATCH_UNITS - 1u) / BATCH_UNITS);
    uint32_t phase =
        (batches == 0u ? 0u : static_cast<uint32_t>(batches - 1u) * BATCH_FRAME_US) + RELAY_US;
    if (phase < ROBOT_PREP_US) phase = ROBOT_PREP_US;
    window_start_us_ = now_us + phase;
    tick_start_us_ = now_us;
}

uint8_t TickAssembler::add_batch(const uint8_t* payload, uint32_t now_us,
                                 uint8_t (*out)[GROUP_MAX], uint8_t* lens, uint8_t max_out,
                                 uint8_t skip) {
    if (payload == nullptr || out == nullptr || lens == nullptr) return 0u;
    const uint8_t* units[BATCH_UNITS];
    uint8_t n = 0u;
    for (uint8_t j = 0; j < BATCH_UNITS; ++j) {
        const uint8_t* u = payload + 1u + j * UNIT_SIZE;
        if (u[0] != NO_ROBOT && (skip & (1u << j)) == 0u) units[n++] = u;
    }
    const uint8_t n_packets = static_cast<uint8_t>((n + 1u) / 2u);
    const uint8_t all_packets =
        static_cast<uint8_t>((robots_ + UNITS_PER_GROUP - 1u) / UNITS_PER_GROUP);
    uint8_t made = 0u;
    for (uint8_t k = 0; k < n_packets && made < max_out; ++k) {
        const uint8_t take = static_cast<uint8_t>(n - 2u * k >= 2u ? 2u : 1u);
        // the units go straight into the packet (group_pack's layout, without its staging copy:
        // this runs on the command -> PWM path)
        uint8_t* const o = out[made];
        copy(o + GROUP_HEADER, units[2u * k], UNIT_SIZE);
        if (take == 2u) copy(o + GROUP_HEADER + UNIT_SIZE, units[2u * k + 1u], UNIT_SIZE);
        // this packet's expected end: the batch's last packet ends RELAY_US after now_us
        const uint32_t end_us =
            now_us + RELAY_US -
            static_cast<uint32_t>(n_packets - 1u - k) * group_air_us_;
        uint8_t slot0 = packet_slot0(packets_, all_packets, rot_, slots_);
        uint16_t window = 0u;
        if (slot0 != NO_SLOT) {
            const int32_t w = static_cast<int32_t>(window_start_us_ - end_us);
            if (w < 0) {
                slot0 = NO_SLOT;  // late: its slot time has passed
            } else {
                window = static_cast<uint16_t>(w > 0xFFFF ? 0xFFFF : w);
            }
        }
        if (slot0 != NO_SLOT) {
            for (uint8_t j = 0; j < take; ++j) {
                const uint8_t s = static_cast<uint8_t>(slot0 + j);
                if (s < MAX_SLOTS) slot_robot_[s] = o[GROUP_HEADER + j * UNIT_SIZE];
            }
        }
        o[0] = MSG_GROUP;
        put16(o + 1, window);
        o[3] = slot0;
        lens[made] = static_cast<uint8_t>(GROUP_HEADER + take * UNIT_SIZE);
        ++made;
        ++packets_;
    }
    units_ = static_cast<uint8_t>(units_ + n);
    return made;
}

}  // namespace v2
}  // namespace fw
}  // namespace daftc
