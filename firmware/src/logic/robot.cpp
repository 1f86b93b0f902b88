// robot.cpp: see robot.h.
#include "robot.h"

#include "fw_config.h"

namespace daftc {
namespace fw {

void Robot::init(uint8_t robot_id, uint8_t reset_status, uint16_t failsafe_ms,
                 uint16_t capabilities) {
    safety_.init(failsafe_ms, reset_status);
    counters_.rx = 0u;
    counters_.bad = 0u;
    counters_.stale = 0u;
    counters_.auth_refused = 0u;
    counters_.v1_refused = 0u;
    capabilities_ = capabilities;
    robot_id_ = robot_id;
    telemetry_seq_ = 0u;
    got_packet_ = false;
    last_ctr_ = 0u;
    have_ctr_ = false;
    last_open_ms_ = 0u;
    refused_slot_ms_ = 0u;
    have_open_ = false;
    have_refused_slot_ = false;
}

RxKind Robot::on_radio(const uint8_t* body, uint8_t len, uint32_t now_ms) {
    ++counters_.rx;
    got_packet_ = true;
    uint8_t id = 0u;
    if (radio_body_check(body, len, &id) != STATUS_OK) {
        ++counters_.bad;
        safety_.update(now_ms);
        return RX_BAD;
    }
    if (id == MSG_COMMAND) {
        Command c;
        c.robot = robot_id_;
        if (command_radio_decode(body, len, &c) != STATUS_OK) {
            ++counters_.bad;
            safety_.update(now_ms);
            return RX_BAD;
        }
        const CommandVerdict v = safety_.on_command(c.seq, c.duty_left, c.duty_right, c.flags,
                                                    c.expiry_ms, now_ms);
        if (v == VERDICT_STALE_SEQ) {
            ++counters_.stale;
            return RX_COMMAND_STALE;
        }
        return RX_COMMAND_APPLIED;
    }
    if (id == MSG_ESTOP) {
        Estop e;
        if (estop_radio_decode(body, len, &e) != STATUS_OK) {
            ++counters_.bad;
            safety_.on_estop(now_ms);  // an ESTOP id is enough reason to stop
            return RX_BAD;
        }
        safety_.on_estop(now_ms);
        return RX_ESTOP;
    }
    ++counters_.bad;  // READY/TELEMETRY never travel gateway -> robot
    safety_.update(now_ms);
    return RX_BAD;
}

uint8_t Robot::build_ack(const Sensors& s, uint8_t* out, uint8_t cap) {
    size_t written = 0u;
    if (!got_packet_) {
        Ready r;
        r.protocol_version = PROTOCOL_VERSION;
        r.schema_hash = SCHEMA_HASH;
        r.build_id = DAFTC_BUILD_ID;
        r.role = ROLE_ROBOT;
        r.capabilities = capabilities_;
        r.max_robots = 0u;
        if (ready_radio_encode(r, out, cap, &written) != STATUS_OK) return 0u;
        return static_cast<uint8_t>(written);
    }
    uint8_t len = 0u;
    if (telemetry_pack(s, telemetry_seq_, static_cast<uint16_t>(s.sample_ms & 0xFFFFu),
                       safety_.last_seq(), safety_.status(), out, cap, &len) != STATUS_OK) {
        return 0u;
    }
    telemetry_seq_ = static_cast<uint8_t>(telemetry_seq_ + 1u);
    return len;
}

GroupResult Robot::on_group(const uint8_t* body, uint8_t len, uint32_t now_ms, uint32_t end_us,
                           v2::AuthSeam& auth) {
    GroupResult out;
    out.kind = RX_BAD;
    out.mine = false;
    out.has_slot = false;
    out.slot_us = 0u;
    out.refused = false;
    v2::GroupEntry e;
    const Status st = v2::group_find(body, len, robot_id_, &e);
    if (st == STATUS_NEED_MORE) {  // a good GROUP for other robots: nothing for us
        safety_.update(now_ms);
        out.kind = RX_NOT_MINE;
        return out;
    }
    ++counters_.rx;
    if (st != STATUS_OK) {
        ++counters_.bad;
        safety_.update(now_ms);
        return out;
    }
    out.mine = true;
    uint32_t ctr = 0u;
    if (auth.open(robot_id_, v2::AUTH_DIR_DOWN, body + e.offset, v2::UNIT_SIZE, &ctr) !=
        v2::AUTH_OK) {
        ++counters_.auth_refused;  // refreshes nothing, like a stale seq
        safety_.update(now_ms);
        out.refused = true;
        // the slot's UPLINK anyway, when nothing opened lately (robot.h, REFUSED_UPLINK_QUIET_MS)
        const bool quiet = !have_open_ || now_ms - last_open_ms_ >= REFUSED_UPLINK_QUIET_MS;
        const bool spaced =
            !have_refused_slot_ || now_ms - refused_slot_ms_ >= REFUSED_UPLINK_QUIET_MS;
        if (e.slot != v2::NO_SLOT && quiet && spaced) {
            have_refused_slot_ = true;
            refused_slot_ms_ = now_ms;
            out.has_slot = true;
            out.slot_us = v2::slot_start_us(end_us, e.window_us, e.slot);
        }
        return out;
    }
    have_open_ = true;
    last_open_ms_ = now_ms;
    got_packet_ = true;
    if (e.slot != v2::NO_SLOT) {
        out.has_slot = true;
        out.slot_us = v2::slot_start_us(end_us, e.window_us, e.slot);
    }
    const v2::CommandUnit& u = e.unit;
    if (have_ctr_ && ctr <= last_ctr_) {  // the 32-bit newer rule (robot.h)
        ++counters_.stale;
        safety_.update(now_ms);
        out.kind = RX_COMMAND_STALE;
        return out;
    }
    have_ctr_ = true;
    last_ctr_ = ctr;
    safety_.apply_command(static_cast<uint16_t>(ctr & 0xFFFFu), u.duty_left, u.duty_right,
                          u.flags, u.expiry_ms, now_ms);
    out.kind = (u.flags & COMMAND_FLAG_ESTOP) != 0u ? RX_ESTOP : RX_COMMAND_APPLIED;
    return out;
}

uint8_t Robot::build_uplink(const Sensors& s, v2::AuthSeam& auth, uint8_t* out, uint8_t cap) {
    uint8_t tb[TELEMETRY_RADIO_BODY_SIZE];
    uint8_t len = 0u;
    if (telemetry_pack(s, telemetry_seq_, static_cast<uint16_t>(s.sample_ms & 0xFFFFu),
                       safety_.last_seq(), safety_.status(), tb, sizeof tb, &len) != STATUS_OK) {
        return 0u;
    }
    const uint8_t n = v2::uplink_pack(robot_id_, tb, len, auth_failures(), auth, out, cap);
    if (n != 0u) telemetry_seq_ = static_cast<uint8_t>(telemetry_seq_ + 1u);
    return n;
}

Status telemetry_pack(const Sensors& s, uint8_t seq, uint16_t timestamp_ms,
                      uint16_t last_command_seq, uint8_t status, uint8_t* out, uint8_t cap,
                      uint8_t* len) {
    Telemetry t;
    t.robot = 0u;  // not sent on the radio
    t.seq = seq;
    t.timestamp_ms = timestamp_ms;
    t.last_command_seq = last_command_seq;
    t.accel_x = s.accel[0];
    t.accel_y = s.accel[1];
    t.accel_z = s.accel[2];
    t.gyro_x = s.gyro[0];
    t.gyro_y = s.gyro[1];
    t.gyro_z = s.gyro[2];
    t.encoder_left = s.encoder_left;
    t.encoder_right = s.encoder_right;
    t.battery = s.battery;
    t.status = static_cast<uint8_t>((status & TELEMETRY_STATUS_MASK) |
                                    (s.imu_ok ? 0u : TELEMETRY_STATUS_IMU_ERROR));
    size_t written = 0u;
    const Status st = telemetry_radio_encode(t, out, cap, &written);
    *len = static_cast<uint8_t>(written);
    return st;
}

}  // namespace fw
}  // namespace daftc
