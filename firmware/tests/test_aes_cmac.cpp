// test_aes_cmac.cpp: AES-128 (FIPS-197) and AES-CMAC (RFC 4493) against the published vectors,
// the streaming interface against the one-shot one, and the constant-time comparison.
#include <string.h>

#include "aes128.h"
#include "auth.h"
#include "auth_vectors.h"
#include "check.h"
#include "cmac.h"

using namespace daftc::fw;

namespace {

bool same(const uint8_t* a, const uint8_t* b, size_t n) { return memcmp(a, b, n) == 0; }

}  // namespace

TEST(aes128_fips197_vectors) {
    for (const authvec::AesVector& v : authvec::AES_VECTORS) {
        Aes128 aes;
        aes128_init(&aes, v.key);
        uint8_t out[16];
        aes128_encrypt(&aes, v.plain, out);
        CHECK(same(out, v.cipher, 16));
        uint8_t inplace[16];
        memcpy(inplace, v.plain, 16);
        aes128_encrypt(&aes, inplace, inplace);  // in == out
        CHECK(same(inplace, v.cipher, 16));
    }
}

TEST(aes128_fips197_key_expansion_last_round_key) {
    // FIPS-197 Appendix A.1: w[40..43] = d014f9a8 c9ee2589 e13f0cc8 b6630ca6
    Aes128 aes;
    aes128_init(&aes, authvec::AES_VECTORS[0].key);
    const uint8_t last[16] = {0xd0, 0x14, 0xf9, 0xa8, 0xc9, 0xee, 0x25, 0x89,
                              0xe1, 0x3f, 0x0c, 0xc8, 0xb6, 0x63, 0x0c, 0xa6};
    CHECK(same(&aes.round_keys[160], last, 16));
    aes128_wipe(&aes);
    uint8_t zeros[AES128_ROUND_KEYS_SIZE] = {0};
    CHECK(same(aes.round_keys, zeros, sizeof zeros));
}

TEST(cmac_rfc4493_subkeys) {
    Cmac key;
    cmac_init(&key, authvec::CMAC_KEY);
    CHECK(same(key.k1, authvec::CMAC_K1, 16));
    CHECK(same(key.k2, authvec::CMAC_K2, 16));
}

TEST(cmac_rfc4493_examples) {
    Cmac key;
    cmac_init(&key, authvec::CMAC_KEY);
    int ok = 0;
    for (const authvec::CmacVector& v : authvec::CMAC_VECTORS) {
        uint8_t mac[16];
        cmac(&key, authvec::CMAC_MSG, v.len, mac);
        if (same(mac, v.mac, 16)) ++ok;
        CHECK(same(mac, v.mac, 16));
    }
    CHECK_EQ(ok, 4);
}

TEST(cmac_streaming_equals_one_shot_at_every_split) {
    Cmac key;
    cmac_init(&key, authvec::CMAC_KEY);
    for (const authvec::CmacVector& v : authvec::CMAC_VECTORS) {
        for (uint8_t a = 0; a <= v.len; ++a) {
            for (uint8_t b = a; b <= v.len; b = static_cast<uint8_t>(b + 7u)) {
                CmacCtx c;
                cmac_begin(&c);
                cmac_update(&c, &key, authvec::CMAC_MSG, a);
                cmac_update(&c, &key, authvec::CMAC_MSG + a, static_cast<size_t>(b - a));
                cmac_update(&c, &key, authvec::CMAC_MSG + b, static_cast<size_t>(v.len - b));
                uint8_t mac[16];
                cmac_final(&c, &key, mac);
                CHECK(same(mac, v.mac, 16));
            }
        }
    }
}

TEST(cmac_every_bit_of_message_and_key_matters) {
    Cmac key;
    cmac_init(&key, authvec::CMAC_KEY);
    uint8_t ref[16];
    cmac(&key, authvec::CMAC_MSG, 40, ref);
    uint8_t msg[40];
    int changed = 0;
    for (uint16_t bit = 0; bit < 40u * 8u; ++bit) {
        memcpy(msg, authvec::CMAC_MSG, sizeof msg);
        msg[bit / 8u] = static_cast<uint8_t>(msg[bit / 8u] ^ (1u << (bit % 8u)));
        uint8_t mac[16];
        cmac(&key, msg, sizeof msg, mac);
        if (!same(mac, ref, 16)) ++changed;
    }
    CHECK_EQ(changed, 320);
    uint8_t k2[16];
    memcpy(k2, authvec::CMAC_KEY, 16);
    k2[15] ^= 1u;
    Cmac other;
    cmac_init(&other, k2);
    uint8_t mac[16];
    cmac(&other, authvec::CMAC_MSG, 40, mac);
    CHECK(!same(mac, ref, 16));
    // a message padded by hand is not the same message (the 10* padding is not ambiguous)
    uint8_t padded[16] = {0};
    padded[0] = 0x80u;
    uint8_t empty_mac[16];
    cmac(&key, padded, 16, mac);
    cmac(&key, padded, 0, empty_mac);
    CHECK(!same(mac, empty_mac, 16));
}

TEST(ct_equal_compares_every_byte) {
    const uint8_t a[4] = {1, 2, 3, 4};
    uint8_t b[4] = {1, 2, 3, 4};
    CHECK(ct_equal(a, b, 4));
    CHECK(ct_equal(a, b, 0));
    for (uint8_t i = 0; i < 4u; ++i) {
        for (uint8_t bit = 0; bit < 8u; ++bit) {
            memcpy(b, a, 4);
            b[i] = static_cast<uint8_t>(b[i] ^ (1u << bit));
            CHECK(!ct_equal(a, b, 4));
        }
    }
}

// auth_tag's one-block path (MAC input 6 + len < 16 bytes: built in place, xored with K2, one
// AES call; the command unit's open) and its streaming path (longer units) against the plain
// CMAC of dir | robot | ctr LE | unit, for every length 0..26, both directions, counters with
// every byte set.
TEST(auth_tag_is_the_truncated_cmac_of_header_and_unit_at_every_length) {
    Cmac key;
    cmac_init(&key, authvec::CMAC_KEY);
    const uint32_t ctrs[3] = {0u, 0x01020304UL, 0xFFFEFDFCUL};
    for (uint8_t len = 0; len <= 26u; ++len) {
        for (uint8_t dir = 0; dir < 2u; ++dir) {
            for (uint32_t ctr : ctrs) {
                uint8_t msg[6 + 26];
                msg[0] = dir;
                msg[1] = static_cast<uint8_t>(7u + len);
                msg[2] = static_cast<uint8_t>(ctr);
                msg[3] = static_cast<uint8_t>(ctr >> 8);
                msg[4] = static_cast<uint8_t>(ctr >> 16);
                msg[5] = static_cast<uint8_t>(ctr >> 24);
                for (uint8_t i = 0; i < len; ++i) msg[6 + i] = static_cast<uint8_t>(i * 37u + len);
                uint8_t want[16];
                cmac(&key, msg, 6u + len, want);
                uint8_t got[4];
                auth_tag(&key, dir, msg[1], ctr, msg + 6, len, got);
                CHECK(same(got, want, 4));
            }
        }
    }
}
