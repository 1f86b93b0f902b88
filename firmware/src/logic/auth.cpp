// auth.cpp: see auth.h.
#include "auth.h"

#include "daftc_protocol.h"

namespace daftc {
namespace fw {

namespace {

void put_u32(uint8_t* p, uint32_t v) {
    p[0] = static_cast<uint8_t>(v);
    p[1] = static_cast<uint8_t>(v >> 8);
    p[2] = static_cast<uint8_t>(v >> 16);
    p[3] = static_cast<uint8_t>(v >> 24);
}

uint32_t get_u32(const uint8_t* p) {
    return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
           (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);
}

}  // namespace

void auth_tag(const Cmac* key, uint8_t dir, uint8_t robot, uint32_t ctr, const uint8_t* unit,
              uint8_t len, uint8_t* tag4) {
    if (AUTH_HEADER_SIZE + len < AES128_BLOCK_SIZE) {
        // One padded block (radio v2's command unit: 6 + 8 = 14 bytes): built in place and
        // xored with K2 in the same pass, one AES call -- RFC 4493's last-block rule without the
        // byte-wise CMAC buffering (the command-to-PWM path, docs/security.md §7; same tag,
        // tested against the streaming CMAC and the RFC vectors).
        const uint8_t* k2 = key->k2;
        uint8_t b[AES128_BLOCK_SIZE];
        b[0] = static_cast<uint8_t>(dir ^ k2[0]);
        b[1] = static_cast<uint8_t>(robot ^ k2[1]);
        b[2] = static_cast<uint8_t>(static_cast<uint8_t>(ctr) ^ k2[2]);
        b[3] = static_cast<uint8_t>(static_cast<uint8_t>(ctr >> 8) ^ k2[3]);
        b[4] = static_cast<uint8_t>(static_cast<uint8_t>(ctr >> 16) ^ k2[4]);
        b[5] = static_cast<uint8_t>(static_cast<uint8_t>(ctr >> 24) ^ k2[5]);
        uint8_t* o = b + AUTH_HEADER_SIZE;
        const uint8_t* kk = k2 + AUTH_HEADER_SIZE;
        for (uint8_t k = 0; k < len; ++k) *o++ = static_cast<uint8_t>(unit[k] ^ *kk++);
        *o++ = static_cast<uint8_t>(0x80u ^ *kk++);
        while (o < b + AES128_BLOCK_SIZE) *o++ = *kk++;  // zero padding ^ K2
        aes128_encrypt(&key->aes, b, b);
        for (uint8_t k = 0; k < AUTH_TAG_SIZE; ++k) tag4[k] = b[k];
        return;
    }
    uint8_t head[AUTH_HEADER_SIZE];
    head[0] = dir;
    head[1] = robot;
    put_u32(&head[2], ctr);
    CmacCtx c;
    cmac_begin(&c);
    cmac_update(&c, key, head, sizeof head);
    cmac_update(&c, key, unit, len);
    uint8_t mac[AES128_BLOCK_SIZE];
    cmac_final(&c, key, mac);
    for (uint8_t i = 0; i < AUTH_TAG_SIZE; ++i) tag4[i] = mac[i];
}

uint32_t auth_reconstruct(const AuthWindow& w, uint16_t ctr_lo) {
    const uint32_t base = w.next >= AUTH_WINDOW ? w.next - AUTH_WINDOW : 0u;
    const uint16_t delta = static_cast<uint16_t>(ctr_lo - static_cast<uint16_t>(base));
    return base + delta;
}

bool auth_window_fresh(const AuthWindow& w, uint32_t c) {
    if (c >= w.next) return true;
    const uint32_t back = w.next - 1u - c;  // 0 = the highest accepted
    if (back >= AUTH_WINDOW) return false;
    return (w.seen & (1UL << back)) == 0u;
}

void auth_window_accept(AuthWindow* w, uint32_t c) {
    if (c >= w->next) {
        const uint32_t shift = c - w->next + 1u;
        w->seen = shift >= 32u ? 0u : (w->seen << shift);
        w->seen |= 1u;
        w->next = c + 1u;
    } else {
        w->seen |= 1UL << (w->next - 1u - c);
    }
}

void AuthEndpoint::begin(const uint8_t* key16, uint8_t robot, AuthRole role, uint32_t tx_next,
                         uint32_t rx_next) {
    has_key_ = key16 != nullptr;
    if (has_key_) {
        cmac_init(&key_, key16);
    } else {
        cmac_wipe(&key_);
    }
    counters_ = AuthCounters();
    robot_ = robot;
    role_ = role;
    tx_next_ = tx_next;
    rx_.next = rx_next;
    rx_.seen = 0xFFFFFFFFUL;  // nothing below the start is accepted
    limit_ = AUTH_COUNTER_LIMIT;
    wanted_ = limit_;
    last_counter_ = 0u;
    last_status_ = AUTH_OK;
    persistent_ = false;
}

void AuthEndpoint::begin_persistent(const uint8_t* key16, uint8_t robot,
                                    uint32_t stored_reservation) {
    begin(key16, robot, AUTH_ROLE_ROBOT, stored_reservation, stored_reservation);
    persistent_ = true;
    limit_ = stored_reservation < AUTH_COUNTER_LIMIT ? stored_reservation : AUTH_COUNTER_LIMIT;
    wanted_ = limit_;
    reserve_for(limit_);
}

void AuthEndpoint::reserve_for(uint32_t c) {
    if (!persistent_) return;
    // keep the reservation at least half a block ahead of every counter in use, so the EEPROM
    // write (~3.4 ms a byte) is done long before the counters reach it
    if (c >= AUTH_COUNTER_LIMIT - AUTH_RESERVE_BLOCK) {
        wanted_ = AUTH_COUNTER_LIMIT;
        return;
    }
    const uint32_t need = c + AUTH_RESERVE_BLOCK / 2u;
    if (need >= wanted_) wanted_ = (need & ~(AUTH_RESERVE_BLOCK - 1u)) + AUTH_RESERVE_BLOCK;
}

bool AuthEndpoint::persist_wanted(uint32_t* value) const {
    if (!persistent_ || wanted_ <= limit_) return false;
    *value = wanted_;
    return true;
}

void AuthEndpoint::persisted(uint32_t value) {
    if (persistent_ && value > limit_ && value <= wanted_) limit_ = value;
}

uint8_t AuthEndpoint::seal(uint8_t* buf, uint8_t len, uint8_t cap) {
    if (!has_key_) {
        last_status_ = AUTH_NO_KEY;
    } else if (cap < AUTH_TRAILER_SIZE || len > cap - AUTH_TRAILER_SIZE) {
        last_status_ = AUTH_NO_ROOM;
    } else if (tx_next_ >= limit_) {
        reserve_for(tx_next_);
        last_status_ = AUTH_EXHAUSTED;
    } else {
        const uint32_t c = tx_next_++;
        buf[len] = static_cast<uint8_t>(c);
        buf[len + 1u] = static_cast<uint8_t>(c >> 8);
        auth_tag(&key_, tx_dir(), robot_, c, buf, len, &buf[len + 2u]);
        reserve_for(c);
        ++counters_.sealed;
        last_counter_ = c;
        last_status_ = AUTH_OK;
        return static_cast<uint8_t>(len + AUTH_TRAILER_SIZE);
    }
    ++counters_.seal_failed;
    return 0u;
}

AuthStatus AuthEndpoint::open(const uint8_t* buf, uint8_t len, uint8_t* unit_len) {
    AuthStatus st = AUTH_OK;
    if (!has_key_) {
        st = AUTH_NO_KEY;
        ++counters_.no_key;
    } else if (len < AUTH_TRAILER_SIZE) {
        st = AUTH_TOO_SHORT;
        ++counters_.too_short;
    } else {
        const uint8_t n = static_cast<uint8_t>(len - AUTH_TRAILER_SIZE);
        const uint16_t lo = static_cast<uint16_t>(buf[n] | (buf[n + 1u] << 8));
        const uint32_t c = auth_reconstruct(rx_, lo);
        uint8_t tag[AUTH_TAG_SIZE];
        auth_tag(&key_, rx_dir(), robot_, c, buf, n, tag);
        if (!ct_equal(tag, &buf[n + 2u], AUTH_TAG_SIZE)) {
            st = AUTH_BAD_TAG;
            ++counters_.bad_tag;
        } else if (!auth_window_fresh(rx_, c)) {
            st = AUTH_REPLAY;
            ++counters_.replayed;
        } else if (c >= limit_) {
            reserve_for(c);  // the next one will be covered once this is persisted
            st = AUTH_UNRESERVED;
            ++counters_.unreserved;
        } else {
            auth_window_accept(&rx_, c);
            // follow the other side (a reboot): own counter >= the highest one seen from it
            if (tx_next_ < rx_.next - 1u) tx_next_ = rx_.next - 1u;
            reserve_for(c);
            reserve_for(tx_next_);
            ++counters_.opened;
            last_counter_ = c;
            *unit_len = n;
        }
    }
    last_status_ = st;
    return st;
}

void AuthEndpoint::wipe() {
    cmac_wipe(&key_);
    has_key_ = false;
}

void auth_key_check_value(const uint8_t* key16, uint8_t* kcv) {
    Aes128 aes;
    aes128_init(&aes, key16);
    uint8_t block[AES128_BLOCK_SIZE] = {0};
    aes128_encrypt(&aes, block, block);
    for (uint8_t i = 0; i < AUTH_KCV_SIZE; ++i) kcv[i] = block[i];
    aes128_wipe(&aes);
}

bool auth_key_valid(const uint8_t* key16, const uint8_t* kcv) {
    uint8_t all_ff = 0xFFu, any = 0u;
    for (uint8_t i = 0; i < AES128_KEY_SIZE; ++i) {
        all_ff = static_cast<uint8_t>(all_ff & key16[i]);
        any = static_cast<uint8_t>(any | key16[i]);
    }
    if (all_ff == 0xFFu || any == 0u) return false;
    uint8_t want[AUTH_KCV_SIZE];
    auth_key_check_value(key16, want);
    return ct_equal(want, kcv, AUTH_KCV_SIZE);
}

void auth_slot_encode(uint32_t reservation, uint8_t* slot6) {
    put_u32(slot6, reservation);
    const uint16_t crc = crc16(slot6, 4u);
    slot6[4] = static_cast<uint8_t>(crc);
    slot6[5] = static_cast<uint8_t>(crc >> 8);
}

bool auth_slot_decode(const uint8_t* slot6, uint32_t* reservation) {
    const uint16_t crc = crc16(slot6, 4u);
    if (slot6[4] != static_cast<uint8_t>(crc) || slot6[5] != static_cast<uint8_t>(crc >> 8)) {
        return false;
    }
    *reservation = get_u32(slot6);
    return true;
}

bool auth_slots_load(const uint8_t* slots, uint32_t* reservation, uint8_t* next_slot) {
    bool found = false;
    uint32_t best = 0u;
    uint8_t best_i = 0u;
    for (uint8_t i = 0; i < AUTH_SLOT_COUNT; ++i) {
        uint32_t s = 0u;
        if (auth_slot_decode(&slots[i * AUTH_SLOT_SIZE], &s) && (!found || s > best)) {
            found = true;
            best = s;
            best_i = i;
        }
    }
    if (!found) return false;
    *reservation = best;
    *next_slot = static_cast<uint8_t>((best_i + 1u) % AUTH_SLOT_COUNT);
    return true;
}

}  // namespace fw
}  // namespace daftc
