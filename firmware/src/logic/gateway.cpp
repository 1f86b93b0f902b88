// gateway.cpp: see gateway.h.
#include "gateway.h"

#include "frame_fast.h"
#include "radio_timing.h"

namespace daftc {
namespace fw {

static uint8_t popcount32(uint32_t v) {
    uint8_t n = 0u;
    while (v != 0u) {
        v &= v - 1u;
        ++n;
    }
    return n;
}

// 1 << k (k < 32) without the AVR's variable 32-bit shift (a loop of ~5 cycles per bit
// position: ~130 cycles for robot 25): a byte from a table, moved by whole bytes.
static inline uint32_t bit32(uint8_t k) {
    const uint32_t v = static_cast<uint32_t>(1u) << (k & 7u);  // an 8-bit shift, 0..7
    switch (k >> 3) {
        case 0: return v;
        case 1: return v << 8;
        case 2: return v << 16;
        default: return v << 24;
    }
}

static void copy(uint8_t* dst, const uint8_t* src, uint8_t n) {
    for (uint8_t i = 0; i < n; ++i) dst[i] = src[i];
}

void Gateway::begin() {
    run_decoder_init(&dec_);
    counters_ = GatewayCounters();
    n_ = 0u;
    rr_ = 0u;
    stats_rr_ = 0u;
    estop_reason_ = 0u;
    configured_ = false;
    config_pending_ = false;
    pending_cfg_ = nullptr;
    estop_now_ = false;
    ready_pending_ = false;
    v2_mode_ = false;
    v2_batch_pending_ = false;
    v2_batch_ = nullptr;
    v2_skip_ = 0u;
    v2_window_pending_ = false;
    v2_stats_due_ = false;
    v2_rot_ = 0u;
    v2_slots_ = 0u;
    v2_answered_ = 0u;
    v2_given_ = 0u;
    team_mask_ = 0u;
    Config c;
    c.channel = DAFTC_RF_CHANNEL;
    c.data_rate = DAFTC_RF_DATA_RATE;
    c.tick_us = DAFTC_TICK_US;
    c.retries = DAFTC_RF_RETRIES;
    c.retry_delay = DAFTC_RF_RETRY_DELAY;
    c.robot_mask = 0u;
    c.address_base[0] = DAFTC_ADDRESS_BASE0;
    c.address_base[1] = DAFTC_ADDRESS_BASE1;
    c.address_base[2] = DAFTC_ADDRESS_BASE2;
    c.address_base[3] = DAFTC_ADDRESS_BASE3;
    apply_config(c, false);
    configured_ = false;
    next_tick_us_ = clock_.micros();
    send_ready();
}

void Gateway::serve_serial() {
    if (config_pending_) {
        Config c;
        const Status st = config_decode(pending_cfg_, CONFIG_PAYLOAD_SIZE, &c);
        config_pending_ = false;  // the decoder may run again: pending_cfg_ is dead from here
        if (st == STATUS_OK) apply_config(c, true);
    }
    drain_serial();
    follow_frame();
    if (ready_pending_) send_ready();
}

// A frame is arriving: take its bytes as they come (one every 11 us at 1 Mbaud) instead of one
// per pass through loop()/poll(), whose own cost (micros(), the schedule checks, the canary:
// ~250 cycles) is more than a byte time, so that a 63-byte COMMAND_BATCH used to be decoded
// ~0.8 ms after its last byte.  Bounded: gives up after FOLLOW_READS empty reads in a row (a
// pause of a few byte times: the host is between frames or gone), and stops at a frame that
// must be handled first (CONFIG, COMMAND_BATCH).  Not used by the radio's idle hooks.
void Gateway::follow_frame() {
    constexpr uint8_t FOLLOW_READS = 48u;  // ~25 cycles each: ~1 200 cycles, ~7 byte times
    uint8_t empty = 0u;
    while (dec_.d.enc_len != 0u && !config_pending_ && !v2_batch_pending_ && !ready_pending_ &&
           empty < FOLLOW_READS) {
        if (drain_serial()) {
            empty = 0u;
        } else {
            ++empty;
        }
    }
}

void Gateway::poll() {
    serve_serial();
    const uint32_t now = clock_.micros();
    if (v2_batch_pending_) {  // v2: relay a batch at once (it is what command -> PWM waits for)
        relay_batch(now);
        return;
    }
    if (v2_stats_due_ && (!v2_window_pending_ ||
                          static_cast<int32_t>(v2_tick_.window_start_us() - now) > 1000)) {
        // the last window's LINK_STATS, after the batch that ended it, unless the next window
        // is about to open (then its idle hook sends it: window_idle)
        v2_stats_due_ = false;
        send_link_stats();
        return;
    }
    if (v2_window_pending_ &&
        static_cast<int32_t>(now - v2_tick_.window_start_us()) >= 0) {
        run_window();
        return;
    }
    if (estop_now_) {
        run_tick(now);  // an extra tick, the regular schedule is unchanged
        return;
    }
    if (static_cast<int32_t>(now - next_tick_us_) >= 0) {
        if (static_cast<uint32_t>(now - next_tick_us_) >= tick_us_) {
            ++counters_.tick_overruns;  // a whole period late: restart the schedule from now
            next_tick_us_ = now;
        }
        next_tick_us_ += tick_us_;
        // v2: the host's batches pace the ticks (run_window); an ESTOP not yet ACKed by every
        // robot is still resent by the v1 tick
        bool estop_pending = false;
        for (uint8_t i = 0; i < n_; ++i) {
            if ((slots_[i].state & SLOT_ESTOP_PENDING) != 0u) estop_pending = true;
        }
        if (!v2_mode_ || estop_pending) run_tick(now);
    }
}

// ---- serial ---------------------------------------------------------------------------------

bool Gateway::drain_serial() {
    const uint16_t lost = serial_.take_overruns();
    counters_.overruns = static_cast<uint16_t>(counters_.overruns + lost);
    bool any = false;
    // A waiting CONFIG stops the reading: the frames after it must see the new team, and its
    // payload stays in the decoder's buffer (valid until the next push) until poll() applies it.
    // The bytes are decoded in place, a run of the receive ring at a time (frame_fast.h
    // decode_run: no call per byte); bytes after a frame that must wait stay in the ring.
    // A READY that is due stops it too (serve_serial sends it, then the reading goes on): the
    // bytes are decoded faster than they arrive now, and two HELLOs in one drain got one READY.
    while (!config_pending_ && !v2_batch_pending_ && !ready_pending_) {
        const uint8_t* run = nullptr;
        const uint8_t n = serial_.peek(&run);
        if (n == 0u) break;
        any = true;
        uint8_t used = 0u;
        while (used < n && !config_pending_ && !v2_batch_pending_ && !ready_pending_) {
            uint8_t id = 0u;
            const uint8_t* payload = nullptr;
            size_t len = 0u;
            Status st = STATUS_NEED_MORE;
            used = static_cast<uint8_t>(
                used + decode_run(&dec_, run + used, static_cast<uint8_t>(n - used), &st, &id,
                                  &payload, &len));
            if (st == STATUS_OK) {
                handle_frame(id, payload, len);
            } else if (st == STATUS_ERR_VERSION) {
                ready_pending_ = true;  // READY's frozen prefix names our version to the sender
            }
            // every other status is NEED_MORE or an error the decoder has already counted
        }
        serial_.consume(used);
    }
    return any;
}

// Out of line: its cases' locals stay off drain_serial's frame (drain runs in the radio's idle hook).
__attribute__((noinline)) void Gateway::handle_frame(uint8_t msg_id, const uint8_t* payload, size_t len) {
    switch (msg_id) {
        case MSG_HELLO: {
            Hello h;
            if (hello_decode(payload, len, &h) != STATUS_OK) {
                ++counters_.range_errors;
                send_error(ERROR_CODE_OUT_OF_RANGE, msg_id, 0u, 0u);
                return;
            }
            ready_pending_ = true;
            if (h.schema_hash != SCHEMA_HASH) {  // same version, other definition: say so too
                send_error(ERROR_CODE_SCHEMA_MISMATCH, MSG_HELLO, 0u,
                           static_cast<uint16_t>(SCHEMA_HASH & 0xFFFFu));  // our hash, low 16 bits
            }
            return;
        }
        case MSG_COMMAND: handle_command(payload, len); return;
        case MSG_COMMAND_BATCH: handle_command_batch(payload, len); return;
        case MSG_ESTOP: handle_estop(payload, len); return;
        case MSG_CONFIG: handle_config(payload, len); return;
        case MSG_ROBOT_ADDRESS: handle_robot_address(payload, len); return;
        default:
            // READY, TELEMETRY, POSE, LINK_STATS, ERROR travel gateway -> host only
            ++counters_.wrong_direction;
            send_error(ERROR_CODE_UNKNOWN_MESSAGE, msg_id, 0u, 0u);
            return;
    }
}

void Gateway::handle_command(const uint8_t* payload, size_t len) {
    Command c;
    if (command_decode(payload, len, &c) != STATUS_OK) {
        ++counters_.range_errors;
        send_error(ERROR_CODE_OUT_OF_RANGE, MSG_COMMAND, 0u, 0u);
        return;
    }
    Slot* s = find_slot(c.robot);
    if (s == nullptr) {
        send_error(configured_ ? ERROR_CODE_UNKNOWN_ROBOT : ERROR_CODE_NOT_CONFIGURED,
                   MSG_COMMAND, c.seq, c.robot);
        return;
    }
    s->cmd.seq = c.seq;
    s->cmd.duty_left = c.duty_left;
    s->cmd.duty_right = c.duty_right;
    s->cmd.flags = c.flags;
    s->cmd.expiry_ms = c.expiry_ms;
    s->received_ms = static_cast<uint16_t>(clock_.millis());
    s->state = static_cast<uint8_t>(s->state | SLOT_HELD);
}

void Gateway::handle_estop(const uint8_t* payload, size_t len) {
    Estop e;
    if (estop_decode(payload, len, &e) != STATUS_OK) {
        e.reason = 0u;  // cannot happen (no range on reason); stop anyway
    }
    estop_reason_ = e.reason;
    for (uint8_t i = 0; i < n_; ++i) {
        slots_[i].state =
            static_cast<uint8_t>((slots_[i].state & ~SLOT_HELD) | SLOT_ESTOP_PENDING);
    }
    estop_now_ = true;
}

void Gateway::handle_config(const uint8_t* payload, size_t len) {
    Config c;
    if (config_decode(payload, len, &c) != STATUS_OK) {
        ++counters_.range_errors;
        send_error(ERROR_CODE_OUT_OF_RANGE, MSG_CONFIG, 0u, 0u);
        return;
    }
    const uint8_t n = popcount32(c.robot_mask);
    if (n > GATEWAY_MAX_ROBOTS) {
        send_error(ERROR_CODE_OUT_OF_RANGE, MSG_CONFIG, 0u, n);
        return;
    }
    pending_cfg_ = payload;  // points into dec_.d.buf; no byte is pushed until it is applied
    config_pending_ = true;  // applied by poll() between ticks
}

void Gateway::handle_robot_address(const uint8_t* payload, size_t len) {
    RobotAddress a;
    if (robot_address_decode(payload, len, &a) != STATUS_OK) {
        ++counters_.range_errors;
        send_error(ERROR_CODE_OUT_OF_RANGE, MSG_ROBOT_ADDRESS, 0u, 0u);
        return;
    }
    Slot* s = find_slot(a.robot);
    if (s == nullptr) {
        send_error(configured_ ? ERROR_CODE_UNKNOWN_ROBOT : ERROR_CODE_NOT_CONFIGURED,
                   MSG_ROBOT_ADDRESS, 0u, a.robot);
        return;
    }
    copy(s->address, a.address, 5u);
    s->state = static_cast<uint8_t>(s->state | SLOT_ADDRESS_SET);
    send_error(ERROR_CODE_OK, MSG_ROBOT_ADDRESS, 0u, a.robot);
}

// ---- team and radio settings --------------------------------------------------------------------

void Gateway::apply_config(const Config& c, bool answer) {
    // Robots that stay in the team keep their counters and address override.  Both tables are
    // sorted by robot address, so this is done in place (no second table on the stack): first
    // drop the robots that left, then merge the new ones in from the back.
    uint8_t kept = 0u;
    for (uint8_t i = 0; i < n_; ++i) {
        if ((c.robot_mask & (static_cast<uint32_t>(1u) << slots_[i].robot)) != 0u) {
            if (kept != i) slots_[kept] = slots_[i];
            ++kept;
        }
    }
    uint8_t n = popcount32(c.robot_mask);
    if (n > GATEWAY_MAX_ROBOTS) n = GATEWAY_MAX_ROBOTS;  // handle_config refuses such a CONFIG
    int16_t j = static_cast<int16_t>(kept) - 1;
    int16_t p = static_cast<int16_t>(n) - 1;
    team_mask_ = 0u;
    for (int16_t robot = 31; robot >= 0 && p >= 0; --robot) {
        if ((c.robot_mask & (static_cast<uint32_t>(1u) << robot)) == 0u) continue;
        team_mask_ |= static_cast<uint32_t>(1u) << robot;
        Slot& s = slots_[p];
        if (j >= 0 && slots_[j].robot == robot) {
            if (p != j) s = slots_[j];
            --j;
        } else {
            s = Slot();
            s.robot = static_cast<uint8_t>(robot);
        }
        if ((s.state & SLOT_ADDRESS_SET) == 0u) {  // derived from the base
            copy(s.address, c.address_base, 4u);
            s.address[4] = s.robot;
        }
        --p;
    }
    n_ = n;
    rr_ = 0u;
    stats_rr_ = 0u;
    tick_us_ = c.tick_us;
    copy(base_, c.address_base, 4u);
    data_rate_ = c.data_rate;
    v2_slots_ = v2::plan_tick(n_, c.data_rate, c.tick_us).slots;
    v2_mode_ = false;  // the next COMMAND_BATCH switches to v2 again
    v2_batch_pending_ = false;
    v2_window_pending_ = false;
    const uint8_t ack_len = static_cast<uint8_t>(TELEMETRY_RADIO_BODY_SIZE);
    const uint8_t tx_len = static_cast<uint8_t>(COMMAND_RADIO_BODY_SIZE);
    const uint8_t min_ard = radio_min_retry_delay(c.data_rate, ack_len);
    retry_delay_eff_ = c.retry_delay < min_ard ? min_ard : c.retry_delay;
    const uint32_t cpu = GATEWAY_TICK_RESERVE_US + GATEWAY_CPU_PER_ROBOT_US * n_;
    const uint32_t budget = tick_us_ > cpu ? tick_us_ - cpu : 0u;
    retries_eff_ = radio_clamp_retries(c.data_rate, retry_delay_eff_, c.retries, n_, tx_len,
                                       ack_len, budget);
    worst_us_ = radio_worst_us(c.data_rate, retry_delay_eff_, retries_eff_, tx_len, ack_len);
    RadioSettings rs;
    rs.channel = c.channel;
    rs.data_rate = c.data_rate;
    rs.retries = retries_eff_;
    rs.retry_delay = retry_delay_eff_;
    radio_ok_ = radio_.configure(rs);
    configured_ = true;
    next_tick_us_ = clock_.micros();
    if (answer) {
        send_error(ERROR_CODE_OK, MSG_CONFIG, 0u,
                   static_cast<uint16_t>(retries_eff_ | (retry_delay_eff_ << 8)));
    }
}

Slot* Gateway::find_slot(uint8_t robot) {
    for (uint8_t i = 0; i < n_; ++i) {
        if (slots_[i].robot == robot) return &slots_[i];
    }
    return nullptr;
}

const Slot* Gateway::slot_for_robot(uint8_t robot) const {
    for (uint8_t i = 0; i < n_; ++i) {
        if (slots_[i].robot == robot) return &slots_[i];
    }
    return nullptr;
}

// ---- radio schedule -------------------------------------------------------------------------

bool Gateway::build_body(Slot& s, uint32_t now_ms, uint8_t* body, uint8_t* len, bool* is_estop) {
    size_t written = 0u;
    // Expiry first, every tick, for every held command (also behind a pending ESTOP): the age is
    // a 16-bit millisecond difference, exact as long as it is looked at within 65 s.
    const uint16_t age = static_cast<uint16_t>(static_cast<uint16_t>(now_ms) - s.received_ms);
    if ((s.state & SLOT_HELD) != 0u && age >= s.cmd.expiry_ms) {  // never past its expiry
        s.state = static_cast<uint8_t>(s.state & ~SLOT_HELD);
        ++counters_.expired;
    }
    if ((s.state & SLOT_ESTOP_PENDING) != 0u) {
        Estop e;
        e.reason = estop_reason_;
        *is_estop = true;
        if (estop_radio_encode(e, body, RADIO_MAX_BODY, &written) != STATUS_OK) return false;
        *len = static_cast<uint8_t>(written);
        return true;
    }
    *is_estop = false;
    if ((s.state & SLOT_HELD) == 0u) return false;
    Command c;
    c.robot = s.robot;
    c.seq = s.cmd.seq;
    c.duty_left = s.cmd.duty_left;
    c.duty_right = s.cmd.duty_right;
    c.flags = s.cmd.flags;
    c.expiry_ms = static_cast<uint16_t>(s.cmd.expiry_ms - age);  // what remains, >= 1
    if (command_radio_encode(c, body, RADIO_MAX_BODY, &written) != STATUS_OK) return false;
    *len = static_cast<uint8_t>(written);
    return true;
}

void Gateway::tick_idle(void* ctx) {
    TickIdle* t = static_cast<TickIdle*>(ctx);
    t->gateway->flush_pending(t);
    (void)t->gateway->drain_serial();
}

void Gateway::flush_pending(TickIdle* t) {
    if (t->slot == nullptr) return;
    Slot* s = t->slot;
    t->slot = nullptr;
    handle_ack(*s, t->result->ack, t->result->ack_len);
}

void Gateway::run_tick(uint32_t start_us) {
    estop_now_ = false;
    ++counters_.ticks;
    const uint8_t n = n_;
    const uint8_t first = rr_;
    rr_ = static_cast<uint8_t>(n == 0u ? 0u : (first + 1u >= n ? 0u : first + 1u));
    // The ACK payload of transaction k is relayed while transaction k + 1 is on the air (from
    // the radio's idle calls), so its encoding overlaps the radio's waiting.
    RadioResult results[2];
    uint8_t cur = 0u;
    TickIdle pending;
    pending.gateway = this;
    pending.slot = nullptr;
    pending.result = nullptr;
    IdleHook idle;
    idle.fn = &Gateway::tick_idle;
    idle.ctx = &pending;
    uint8_t started = 0u;
    for (uint8_t k = 0; k < n && !config_pending_; ++k) {
        uint8_t i = static_cast<uint8_t>(first + k);
        if (i >= n) i = static_cast<uint8_t>(i - n);
        Slot& s = slots_[i];
        uint8_t body[RADIO_MAX_BODY];
        uint8_t len = 0u;
        bool is_estop = false;
        if (!build_body(s, clock_.millis(), body, &len, &is_estop)) continue;
        // Start only what ends, even in the worst case, within the tick (the first always).
        const uint32_t elapsed = clock_.micros() - start_us;
        if (started > 0u && elapsed + worst_us_ > tick_us_) {
            ++counters_.deferred;
            continue;
        }
        ++started;
        RadioResult& r = results[cur];
        r.acked = false;
        r.timed_out = false;
        r.arc = 0u;
        r.rpd = 0u;
        r.ack_len = 0u;
        radio_.transact(s.address, body, len, worst_us_ + GATEWAY_RADIO_MARGIN_US, &idle, &r);
        flush_pending(&pending);  // if the radio never called idle
        account(s, r, is_estop);
        if (r.acked && r.ack_len > 0u) {
            pending.slot = &s;
            pending.result = &r;
            cur ^= 1u;
        }
        drain_serial();
    }
    flush_pending(&pending);
    send_link_stats();
}

void Gateway::account(Slot& s, const RadioResult& r, bool is_estop) {
    ++s.sent;
    s.state = static_cast<uint8_t>(r.rpd != 0u ? (s.state | SLOT_SIGNAL_OK)
                                               : (s.state & ~SLOT_SIGNAL_OK));
    if (r.acked) {
        ++s.acked;
        s.retries += r.arc;
        if (is_estop) s.state = static_cast<uint8_t>(s.state & ~SLOT_ESTOP_PENDING);
    } else {
        ++s.lost;
        s.retries += r.timed_out ? 0u : retries_eff_;
    }
}

void Gateway::handle_ack(Slot& s, const uint8_t* ack, uint8_t len) {
    // A READY of another length is a robot of another protocol version: its frozen prefix (id,
    // version, schema hash) still names both, whatever follows.
    if (len >= 6u && ack[0] == MSG_READY && len != READY_RADIO_BODY_SIZE) {
        s.state = static_cast<uint8_t>(s.state | SLOT_READY_SEEN);
        const uint32_t hash = static_cast<uint32_t>(ack[2]) | (static_cast<uint32_t>(ack[3]) << 8) |
                              (static_cast<uint32_t>(ack[4]) << 16) |
                              (static_cast<uint32_t>(ack[5]) << 24);
        if (ack[1] != PROTOCOL_VERSION) {
            send_error(ERROR_CODE_VERSION_MISMATCH, MSG_READY, 0u, s.robot);
        } else if (hash != SCHEMA_HASH) {
            send_error(ERROR_CODE_SCHEMA_MISMATCH, MSG_READY, 0u, s.robot);
        } else {
            ++counters_.ack_errors;  // our version, yet not our READY's length: a bad body
        }
        return;
    }
    uint8_t id = 0u;
    if (radio_body_check(ack, len, &id) != STATUS_OK) {
        ++counters_.ack_errors;
        return;
    }
    if (id == MSG_TELEMETRY) {
        Telemetry t;
        if (telemetry_radio_decode(ack, len, &t) != STATUS_OK) {
            ++counters_.ack_errors;
            return;
        }
        t.robot = s.robot;
        uint8_t payload[TELEMETRY_PAYLOAD_SIZE];
        size_t written = 0u;
        if (telemetry_encode(t, payload, sizeof payload, &written) != STATUS_OK) {
            ++counters_.ack_errors;
            return;
        }
        send_frame(MSG_TELEMETRY, payload, written);
        ++counters_.telemetry;
    } else if (id == MSG_READY) {
        Ready r;
        if (ready_radio_decode(ack, len, &r) != STATUS_OK) {
            ++counters_.ack_errors;
            return;
        }
        s.state = static_cast<uint8_t>(s.state | SLOT_READY_SEEN);
        if (r.protocol_version != PROTOCOL_VERSION) {
            send_error(ERROR_CODE_VERSION_MISMATCH, MSG_READY, 0u, s.robot);
        } else if (r.schema_hash != SCHEMA_HASH) {
            send_error(ERROR_CODE_SCHEMA_MISMATCH, MSG_READY, 0u, s.robot);
        }
    } else {
        ++counters_.ack_errors;  // COMMAND/ESTOP never travel robot -> gateway
    }
}

// ---- radio schedule v2 (radio_v2.h) ------------------------------------------------------------

// Not inlined into drain_serial (which the radio's idle hook calls deep in a v1 tick): its
// locals would sit on the stack of every drain.
__attribute__((noinline)) void Gateway::handle_command_batch(const uint8_t* payload,
                                                             size_t len) {
    // The frame decoder has checked the length; the used units are checked one by one below
    // (unused ones, robot 0xFF, are ignored whatever they hold).
    if (len != COMMAND_BATCH_PAYLOAD_SIZE ||
        (payload[0] & static_cast<uint8_t>(~v2::BATCH_FIRST)) != 0u) {
        ++counters_.range_errors;
        send_error(ERROR_CODE_OUT_OF_RANGE, MSG_COMMAND_BATCH, 0u, 0u);
        return;
    }
    // every used unit must be a valid unit; a bad one refuses the whole frame (unit_ok: the
    // checks of unit_decode on the bytes, without decoding: this runs on the command -> PWM path)
    for (uint8_t j = 0; j < v2::BATCH_UNITS; ++j) {
        const uint8_t* u = payload + 1u + j * v2::UNIT_SIZE;
        if (u[0] == v2::NO_ROBOT) continue;
        if (!v2::unit_ok(u)) {
            ++counters_.range_errors;
            send_error(ERROR_CODE_OUT_OF_RANGE, MSG_COMMAND_BATCH, 0u, u[0]);
            return;
        }
    }
    uint8_t skip = 0u;
    bool any = false;
    for (uint8_t j = 0; j < v2::BATCH_UNITS; ++j) {
        const uint8_t* u = payload + 1u + j * v2::UNIT_SIZE;
        if (u[0] == v2::NO_ROBOT) continue;
        // a bit test, not find_slot's scan of the team table (u[0] <= 31: unit_ok)
        if ((team_mask_ & bit32(u[0])) == 0u) {  // not in the team: answered, the others go out
            const uint16_t ctr = static_cast<uint16_t>(u[8] | (static_cast<uint16_t>(u[9]) << 8));
            send_error(configured_ ? ERROR_CODE_UNKNOWN_ROBOT : ERROR_CODE_NOT_CONFIGURED,
                       MSG_COMMAND_BATCH, ctr, u[0]);
            skip = static_cast<uint8_t>(skip | (1u << j));
            continue;
        }
        any = true;
    }
    if (!any) return;
    v2_batch_ = payload;  // points into dec_.d.buf; no byte is pushed until it is relayed
    v2_skip_ = skip;
    v2_mode_ = true;
    v2_batch_pending_ = true;  // relayed by poll(); the serial line waits until then
}

// noinline (also run_window): poll() is the root of every v1 tick, and these functions' buffers
// (two GROUP packets) must not sit in its frame under the whole v1 path.
__attribute__((noinline)) void Gateway::relay_batch(uint32_t now_us) {
    v2_batch_pending_ = false;
    const bool first = (v2_batch_[0] & v2::BATCH_FIRST) != 0u;
    if (first || !v2_window_pending_) {  // a new tick, phase-locked to the host's first batch
        if (v2_window_pending_) ++counters_.tick_overruns;  // the last window never opened
        // slots rotate only when they do not all fit (else the first batches' robots, whose
        // units came first, take the first slots)
        v2_tick_.set_rotation(v2_slots_ < n_ ? v2_rot_ : 0u);
        v2_rot_ = static_cast<uint8_t>(v2_rot_ + 1u);
        v2_tick_.reset(now_us, n_, v2_slots_);
        v2_window_pending_ = true;
    }
    uint8_t pk[2][v2::GROUP_MAX];
    uint8_t lens[2];
    const uint8_t n = v2_tick_.add_batch(v2_batch_, now_us, pk, lens, 2u, v2_skip_);
    if (n == 0u) return;
    const uint8_t* bodies[2] = {pk[0], pk[1]};
    uint8_t addr[5];
    copy(addr, base_, 4u);
    addr[4] = v2::BROADCAST_ADDRESS_BYTE;
    ++counters_.v2_batches;
    counters_.v2_groups = static_cast<uint16_t>(counters_.v2_groups + n);
    if (!radio_.broadcast(addr, bodies, lens, n, nullptr)) ++counters_.v2_tx_failed;
}

void Gateway::window_idle(void* ctx) {
    Gateway* g = static_cast<Gateway*>(ctx);
    (void)g->drain_serial();  // a batch that comes now waits (not relayed)
    // the previous window's LINK_STATS (see run_window), when it fits the TX ring beside this
    // window's TELEMETRY_V2 frames
    if (g->v2_stats_due_ &&
        g->serial_.tx_free() >= static_cast<uint16_t>(LINK_STATS_PAYLOAD_SIZE + FRAME_OVERHEAD +
                                                      v2::UPLINK_FRAME_MAX + 2u)) {
        g->v2_stats_due_ = false;
        g->send_link_stats();
    }
}

void Gateway::uplink_sink(void* ctx, const uint8_t* body, uint8_t len, uint32_t at_us) {
    Gateway* g = static_cast<Gateway*>(ctx);
    const uint32_t start = g->v2_tick_.window_start_us();
    const uint32_t since = static_cast<uint32_t>(at_us - start);
    // the slot whose packet this is: it was read after its own air time, within the slot or
    // (gateway busy) later; the robot byte decides, the slot owner must match
    const uint8_t robot = len >= 2u ? body[1] : v2::NO_ROBOT;
    uint8_t slot = v2::NO_SLOT;
    for (uint8_t k = 0; k < 32u; ++k) {
        if (g->v2_tick_.slot_robot(k) == robot) {
            slot = k;
            break;
        }
    }
    if (slot == v2::NO_SLOT || since + v2::SLOT_US < static_cast<uint32_t>(slot) * v2::SLOT_US) {
        ++g->counters_.v2_bad_uplinks;  // nobody's slot, or heard before its slot began
        return;
    }
    if ((g->v2_answered_ & bit32(slot)) != 0u) {
        ++g->counters_.v2_bad_uplinks;  // a second UPLINK in one slot
        return;
    }
    // checked and framed in one pass straight from the radio bytes (no decode + re-encode)
    uint8_t frame[v2::UPLINK_FRAME_MAX];
    Status why = STATUS_OK;
    const uint8_t n = v2::uplink_frame(body, len, robot, frame, sizeof frame, &why);
    if (n == 0u) {
        ++g->counters_.v2_bad_uplinks;
        return;
    }
    g->v2_answered_ |= bit32(slot);
    if (g->serial_.write(frame, n) != n) ++g->counters_.tx_dropped;
    ++g->counters_.v2_uplinks;
}

// A TELEMETRY_V2 frame fits the serial TX ring without waiting (uplink_sink never blocks in
// write(): while it waited, the host's next FIRST batch was not seen and UPLINKs piled up).
bool Gateway::window_ready(void* ctx) {
    return static_cast<Gateway*>(ctx)->serial_.tx_free() >= v2::UPLINK_FRAME_MAX;
}

// The window ends early when every slot given has been answered, or when the host's NEXT tick
// has begun (a FIRST batch is waiting: its commands come before any late UPLINK of this one).
bool Gateway::window_done(void* ctx) {
    const Gateway* g = static_cast<const Gateway*>(ctx);
    if ((g->v2_answered_ & g->v2_given_) == g->v2_given_) return true;
    return g->v2_batch_pending_ && (g->v2_batch_[0] & v2::BATCH_FIRST) != 0u;
}

__attribute__((noinline)) void Gateway::run_window() {
    v2_window_pending_ = false;
    ++counters_.v2_ticks;
    ++counters_.ticks;
    uint8_t addr[5];
    copy(addr, base_, 4u);
    addr[4] = v2::GATEWAY_ADDRESS_BYTE;
    // a guard past the last slot (a robot's slot timing is not known to the microsecond), but
    // never into the next tick's first batch (v2::WINDOW_END_MARGIN_US)
    uint32_t until = v2_tick_.window_start_us() +
                     static_cast<uint32_t>(v2_slots_) * v2::SLOT_US + v2::WINDOW_GUARD_US;
    const uint32_t deadline = v2_tick_.tick_start_us() + tick_us_ - v2::WINDOW_END_MARGIN_US;
    if (static_cast<int32_t>(until - deadline) > 0) until = deadline;
    IdleHook idle;
    idle.fn = &Gateway::window_idle;
    idle.ctx = this;
    PacketSink sink;
    sink.fn = &Gateway::uplink_sink;
    sink.ctx = this;
    sink.done = &Gateway::window_done;
    sink.ready = &Gateway::window_ready;
    v2_answered_ = 0u;
    v2_given_ = 0u;
    for (uint8_t k = 0; k < v2_slots_ && k < 32u; ++k) {
        if (v2_tick_.slot_robot(k) != v2::NO_ROBOT) v2_given_ |= bit32(k);
    }
    radio_.listen(addr, until, &idle, &sink);
    // LINK_STATS' per-robot counters in v2: sent = slots given, acked = UPLINKs relayed
    for (uint8_t k = 0; k < v2_slots_ && k < 32u; ++k) {
        const uint8_t r = v2_tick_.slot_robot(k);
        if (r == v2::NO_ROBOT) continue;
        // slots_ is in robot order, and so are the slots when the host sends its units in order
        Slot* s = k < n_ && slots_[k].robot == r ? &slots_[k] : find_slot(r);
        if (s == nullptr) continue;
        ++s->sent;
        if ((v2_answered_ & bit32(k)) != 0u) {
            ++s->acked;
        } else {
            ++s->lost;
        }
    }
    // The LINK_STATS frame (~4 000 cycles to build and queue, ~0.7 ms in the FIL harness with
    // the receive interrupts) waits when the host's next FIRST batch ended the window: that
    // batch is relayed first (command -> PWM), and the frame goes out between batches or in the
    // next window's idle time, never just before a window opens (its first slots were missed).
    if (v2_batch_pending_) {
        v2_stats_due_ = true;
    } else {
        v2_stats_due_ = false;
        send_link_stats();
    }
}

// ---- sending ------------------------------------------------------------------------------------

void Gateway::send_frame(uint8_t msg_id, const uint8_t* payload, size_t len) {
    uint8_t out[MAX_ENCODED_FRAME];
    size_t written = 0u;
    if (frame_encode(msg_id, payload, len, out, sizeof out, &written) != STATUS_OK) {
        ++counters_.tx_dropped;
        return;
    }
    if (serial_.write(out, written) != written) ++counters_.tx_dropped;
}

void Gateway::send_ready() {
    ready_pending_ = false;
    Ready r;
    r.protocol_version = PROTOCOL_VERSION;
    r.schema_hash = SCHEMA_HASH;
    r.build_id = DAFTC_BUILD_ID;
    r.role = ROLE_GATEWAY;
    r.capabilities = static_cast<uint16_t>((radio_ok_ ? CAPABILITIES_RADIO : 0u) | extra_caps_);
    r.max_robots = GATEWAY_MAX_ROBOTS;
    uint8_t payload[READY_PAYLOAD_SIZE];
    size_t written = 0u;
    if (ready_encode(r, payload, sizeof payload, &written) != STATUS_OK) {
        ++counters_.tx_dropped;
        return;
    }
    send_frame(MSG_READY, payload, written);
}

void Gateway::send_error(uint8_t code, uint8_t ref_id, uint16_t ref_seq, uint16_t detail) {
    Error e;
    e.code = code;
    e.ref_id = ref_id;
    e.ref_seq = ref_seq;
    e.detail = detail;
    uint8_t payload[ERROR_PAYLOAD_SIZE];
    size_t written = 0u;
    if (error_encode(e, payload, sizeof payload, &written) != STATUS_OK) {
        ++counters_.tx_dropped;
        return;
    }
    send_frame(MSG_ERROR, payload, written);
}

void Gateway::send_link_stats() {
    if (n_ == 0u) return;
    if (stats_rr_ >= n_) stats_rr_ = 0u;
    const Slot& s = slots_[stats_rr_];
    stats_rr_ = static_cast<uint8_t>(stats_rr_ + 1u >= n_ ? 0u : stats_rr_ + 1u);
    const DecoderCounters& d = dec_.d.counters;
    LinkStats m;
    m.robot = s.robot;
    m.sent = s.sent;
    m.acked = s.acked;
    m.retries = s.retries;
    m.lost = s.lost;
    m.signal_ok = (s.state & SLOT_SIGNAL_OK) != 0u ? 1u : 0u;
    m.serial_crc_errors = d.crc;
    m.serial_framing_errors = static_cast<uint16_t>(d.cobs + d.oversize + d.truncated +
                                                    d.bad_length + counters_.range_errors);
    m.serial_unknown =
        static_cast<uint16_t>(d.unknown_id + d.version + counters_.wrong_direction);
    m.serial_overruns = counters_.overruns;
    m.uptime_ms = clock_.millis();
    uint8_t payload[LINK_STATS_PAYLOAD_SIZE];
    size_t written = 0u;
    if (link_stats_encode(m, payload, sizeof payload, &written) != STATUS_OK) {
        ++counters_.tx_dropped;
        return;
    }
    send_frame(MSG_LINK_STATS, payload, written);
}

}  // namespace fw
}  // namespace daftc
