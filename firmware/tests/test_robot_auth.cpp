// test_robot_auth.cpp: a keyed Robot (RobotAuth, auth_seam.h) on radio schedule v2 (issue 15):
// what it reports refusing (the UPLINK's auth_failures) and the slot a refused unit still gets
// (robot.h, REFUSED_UPLINK_QUIET_MS) -- so a host with the wrong key hears the robot and can name
// it, and a forged GROUP never moves a working robot's slot.
#include <string.h>

#include "auth_seam.h"
#include "check.h"
#include "robot.h"

using namespace daftc;
using namespace daftc::fw;
using namespace daftc::fw::v2;

namespace {

const uint8_t KEY[16] = {0x10, 0x21, 0x32, 0x43, 0x54, 0x65, 0x76, 0x87,
                         0x98, 0xa9, 0xba, 0xcb, 0xdc, 0xed, 0xfe, 0x0f};
const uint8_t OTHER[16] = {0x5a, 0x21, 0x32, 0x43, 0x54, 0x65, 0x76, 0x87,
                           0x98, 0xa9, 0xba, 0xcb, 0xdc, 0xed, 0xfe, 0x0f};
constexpr uint8_t ROBOT = 3u;

struct Rig {
    Robot robot;
    RobotAuth auth;
    AuthEndpoint host;
    Sensors s;
    explicit Rig(const uint8_t* robot_key) {
        robot.init(ROBOT, 0u, 100u, CAPABILITIES_RADIO);
        auth.endpoint().begin(robot_key, ROBOT, AUTH_ROLE_ROBOT, 0u, 0u);
        auth.set_keyed(true);
        host.begin(KEY, ROBOT, AUTH_ROLE_HOST, 0u, 0u);
        s = Sensors();
        s.imu_ok = true;
    }
    // a GROUP with the host's sealed unit for ROBOT in slot 0 (forged: its tag's bytes flipped)
    GroupResult group(uint32_t now_ms, bool forged = false) {
        uint8_t unit[UNIT_SIZE + 2];
        CommandUnit u;
        memset(&u, 0, sizeof u);
        u.robot = ROBOT;
        u.duty_left = 40;
        u.duty_right = -40;
        u.flags = COMMAND_FLAG_ENABLE;
        u.expiry_ms = 100u;
        unit_encode(u, unit);
        CHECK_EQ(auth_seal(host, unit, UNIT_BODY, sizeof unit), UNIT_SIZE);
        if (forged) unit[UNIT_SIZE - 1] ^= 0x5Au;
        uint8_t body[GROUP_MAX];
        const uint8_t n = group_pack(unit, 1u, 0u, 1000u, body);
        CHECK(n != 0u);
        return robot.on_group(body, n, now_ms, now_ms * 1000u, auth);
    }
    // the UPLINK's auth_failures byte (and whether the host's key opens it)
    uint8_t uplink_failures(bool* host_opens) {
        uint8_t up[RADIO_MAX_PAYLOAD];
        const uint8_t n = robot.build_uplink(s, auth, up, sizeof up);
        CHECK_EQ(n, UPLINK_SIZE);
        uint8_t cov = 0u;
        *host_opens = auth_open(host, up + 1, static_cast<uint8_t>(n - 1u), &cov) == daftc::fw::AUTH_OK;
        return up[1u + UPLINK_COVERED - 1u];
    }
};

}  // namespace

TEST(robot_auth_wrong_key_robot_still_answers_in_its_slot_rate_limited) {
    Rig r(OTHER);  // provisioned with another key than the host's
    GroupResult g = r.group(1000u);
    CHECK(g.mine);
    CHECK(g.has_slot);  // refused, but nothing opened lately: the slot's UPLINK anyway
    CHECK(g.kind == RX_BAD);
    CHECK(!r.robot.safety().motors_enabled());  // never drives
    bool opens = true;
    CHECK_EQ(r.uplink_failures(&opens), 1u);
    CHECK(!opens);  // the host's key fails on it: "its uplinks fail authentication"
    for (uint32_t t = 1010u; t < 1100u; t += 10u) CHECK(!r.group(t).has_slot);  // < 100 ms
    CHECK(r.group(1100u).has_slot);  // 10 Hz at most
    CHECK_EQ(r.robot.counters().auth_refused, 11u);
    CHECK_EQ(r.robot.auth_failures(), 11u);
}

TEST(robot_auth_forged_units_never_give_a_working_robot_a_slot) {
    Rig r(KEY);
    uint32_t v = 0u;
    while (r.auth.endpoint().persist_wanted(&v)) r.auth.endpoint().persisted(v);
    GroupResult g = r.group(1000u);
    CHECK(g.kind == RX_COMMAND_APPLIED && g.has_slot);
    // forged units within 100 ms of a genuine one: counted, no slot
    for (uint32_t t = 1001u; t < 1100u; t += 7u) CHECK(!r.group(t, true).has_slot);
    const uint16_t refused = r.robot.counters().auth_refused;
    CHECK(refused > 10u);
    bool opens = false;
    CHECK_EQ(r.uplink_failures(&opens), static_cast<uint8_t>(refused));  // reported, covered
    CHECK(opens);
    // v1 COMMANDs refused by the keyed gate count too
    r.robot.count_v1_refused();
    CHECK_EQ(r.robot.auth_failures(), static_cast<uint8_t>(refused + 1u));
    // a robot whose host went quiet (no unit opened for 100 ms) answers a refused one again
    CHECK(r.group(1200u, true).has_slot);
}

TEST(robot_auth_failures_wrap_modulo_256) {
    Rig r(OTHER);
    for (uint32_t k = 0; k < 300u; ++k) (void)r.group(1000u + k);
    CHECK_EQ(r.robot.counters().auth_refused, 300u);
    CHECK_EQ(r.robot.auth_failures(), static_cast<uint8_t>(300u & 0xFFu));
}
