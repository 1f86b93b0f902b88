// aes128.cpp: see aes128.h.  A byte-oriented AES-128 (FIPS-197 section 5.1, encryption only).
#include "aes128.h"

namespace daftc {
namespace fw {

namespace {

const uint8_t SBOX[256] DAFTC_PROGMEM = {
    0x63, 0x7c, 0x77, 0x7b, 0xf2, 0x6b, 0x6f, 0xc5, 0x30, 0x01, 0x67, 0x2b, 0xfe, 0xd7, 0xab, 0x76,
    0xca, 0x82, 0xc9, 0x7d, 0xfa, 0x59, 0x47, 0xf0, 0xad, 0xd4, 0xa2, 0xaf, 0x9c, 0xa4, 0x72, 0xc0,
    0xb7, 0xfd, 0x93, 0x26, 0x36, 0x3f, 0xf7, 0xcc, 0x34, 0xa5, 0xe5, 0xf1, 0x71, 0xd8, 0x31, 0x15,
    0x04, 0xc7, 0x23, 0xc3, 0x18, 0x96, 0x05, 0x9a, 0x07, 0x12, 0x80, 0xe2, 0xeb, 0x27, 0xb2, 0x75,
    0x09, 0x83, 0x2c, 0x1a, 0x1b, 0x6e, 0x5a, 0xa0, 0x52, 0x3b, 0xd6, 0xb3, 0x29, 0xe3, 0x2f, 0x84,
    0x53, 0xd1, 0x00, 0xed, 0x20, 0xfc, 0xb1, 0x5b, 0x6a, 0xcb, 0xbe, 0x39, 0x4a, 0x4c, 0x58, 0xcf,
    0xd0, 0xef, 0xaa, 0xfb, 0x43, 0x4d, 0x33, 0x85, 0x45, 0xf9, 0x02, 0x7f, 0x50, 0x3c, 0x9f, 0xa8,
    0x51, 0xa3, 0x40, 0x8f, 0x92, 0x9d, 0x38, 0xf5, 0xbc, 0xb6, 0xda, 0x21, 0x10, 0xff, 0xf3, 0xd2,
    0xcd, 0x0c, 0x13, 0xec, 0x5f, 0x97, 0x44, 0x17, 0xc4, 0xa7, 0x7e, 0x3d, 0x64, 0x5d, 0x19, 0x73,
    0x60, 0x81, 0x4f, 0xdc, 0x22, 0x2a, 0x90, 0x88, 0x46, 0xee, 0xb8, 0x14, 0xde, 0x5e, 0x0b, 0xdb,
    0xe0, 0x32, 0x3a, 0x0a, 0x49, 0x06, 0x24, 0x5c, 0xc2, 0xd3, 0xac, 0x62, 0x91, 0x95, 0xe4, 0x79,
    0xe7, 0xc8, 0x37, 0x6d, 0x8d, 0xd5, 0x4e, 0xa9, 0x6c, 0x56, 0xf4, 0xea, 0x65, 0x7a, 0xae, 0x08,
    0xba, 0x78, 0x25, 0x2e, 0x1c, 0xa6, 0xb4, 0xc6, 0xe8, 0xdd, 0x74, 0x1f, 0x4b, 0xbd, 0x8b, 0x8a,
    0x70, 0x3e, 0xb5, 0x66, 0x48, 0x03, 0xf6, 0x0e, 0x61, 0x35, 0x57, 0xb9, 0x86, 0xc1, 0x1d, 0x9e,
    0xe1, 0xf8, 0x98, 0x11, 0x69, 0xd9, 0x8e, 0x94, 0x9b, 0x1e, 0x87, 0xe9, 0xce, 0x55, 0x28, 0xdf,
    0x8c, 0xa1, 0x89, 0x0d, 0xbf, 0xe6, 0x42, 0x68, 0x41, 0x99, 0x2d, 0x0f, 0xb0, 0x54, 0xbb, 0x16,
};

inline uint8_t sbox(uint8_t x) { return DAFTC_READ_SBOX(SBOX, x); }

// Multiplication by x in GF(2^8) without a branch on the secret byte.
inline uint8_t xtime(uint8_t x) {
    return static_cast<uint8_t>((x << 1) ^ (static_cast<uint8_t>(-(x >> 7)) & 0x1bu));
}

}  // namespace

void aes128_init(Aes128* aes, const uint8_t* key) {
    uint8_t* w = aes->round_keys;
    for (uint8_t i = 0; i < AES128_KEY_SIZE; ++i) w[i] = key[i];
    uint8_t rcon = 0x01u;
    for (uint8_t i = AES128_KEY_SIZE; i < AES128_ROUND_KEYS_SIZE; i = static_cast<uint8_t>(i + 4u)) {
        uint8_t t0 = w[i - 4u], t1 = w[i - 3u], t2 = w[i - 2u], t3 = w[i - 1u];
        if ((i & 15u) == 0u) {  // RotWord, SubWord, Rcon
            const uint8_t r = t0;
            t0 = static_cast<uint8_t>(sbox(t1) ^ rcon);
            t1 = sbox(t2);
            t2 = sbox(t3);
            t3 = sbox(r);
            rcon = xtime(rcon);
        }
        w[i] = static_cast<uint8_t>(w[i - 16u] ^ t0);
        w[i + 1u] = static_cast<uint8_t>(w[i - 15u] ^ t1);
        w[i + 2u] = static_cast<uint8_t>(w[i - 14u] ^ t2);
        w[i + 3u] = static_cast<uint8_t>(w[i - 13u] ^ t3);
    }
}

// -O2 for this one function on the AVR: 18 % fewer cycles a block than -Os (tools/auth_bench.cpp).
// GCC only (clang, the fuzz build, has no such attribute; the host builds are -O1/-O2 anyway).
#if defined(__AVR__) && defined(__GNUC__) && !defined(__clang__)
#define DAFTC_AES_OPTIMIZE __attribute__((optimize("O2")))
#else
#define DAFTC_AES_OPTIMIZE
#endif

DAFTC_AES_OPTIMIZE void aes128_encrypt_portable(const Aes128* aes, const uint8_t* in, uint8_t* out) {
    uint8_t s[AES128_BLOCK_SIZE];
    const uint8_t* rk = aes->round_keys;
    for (uint8_t i = 0; i < AES128_BLOCK_SIZE; ++i) s[i] = static_cast<uint8_t>(in[i] ^ rk[i]);
    for (uint8_t round = 1; round <= 10u; ++round) {
        rk += AES128_BLOCK_SIZE;
        // SubBytes and ShiftRows together (the state is column-major: s[4c + r], and row r
        // moves r columns left: t[4c + r] = S(s[4((c + r) mod 4) + r]))
        uint8_t t[AES128_BLOCK_SIZE];
        t[0] = sbox(s[0]);   t[4] = sbox(s[4]);   t[8] = sbox(s[8]);   t[12] = sbox(s[12]);
        t[1] = sbox(s[5]);   t[5] = sbox(s[9]);   t[9] = sbox(s[13]);  t[13] = sbox(s[1]);
        t[2] = sbox(s[10]);  t[6] = sbox(s[14]);  t[10] = sbox(s[2]);  t[14] = sbox(s[6]);
        t[3] = sbox(s[15]);  t[7] = sbox(s[3]);   t[11] = sbox(s[7]);  t[15] = sbox(s[11]);
        if (round < 10u) {  // MixColumns, then AddRoundKey, into the state
            for (uint8_t c = 0; c < 16u; c = static_cast<uint8_t>(c + 4u)) {
                const uint8_t a0 = t[c], a1 = t[c + 1u], a2 = t[c + 2u], a3 = t[c + 3u];
                const uint8_t all = static_cast<uint8_t>(a0 ^ a1 ^ a2 ^ a3);
                s[c] = static_cast<uint8_t>(a0 ^ all ^ xtime(static_cast<uint8_t>(a0 ^ a1)) ^ rk[c]);
                s[c + 1u] = static_cast<uint8_t>(a1 ^ all ^ xtime(static_cast<uint8_t>(a1 ^ a2)) ^
                                                 rk[c + 1u]);
                s[c + 2u] = static_cast<uint8_t>(a2 ^ all ^ xtime(static_cast<uint8_t>(a2 ^ a3)) ^
                                                 rk[c + 2u]);
                s[c + 3u] = static_cast<uint8_t>(a3 ^ all ^ xtime(static_cast<uint8_t>(a3 ^ a0)) ^
                                                 rk[c + 3u]);
            }
        } else {
            for (uint8_t i = 0; i < AES128_BLOCK_SIZE; ++i) s[i] = static_cast<uint8_t>(t[i] ^ rk[i]);
        }
    }
    for (uint8_t i = 0; i < AES128_BLOCK_SIZE; ++i) out[i] = s[i];
}


#if defined(__AVR__)
// The AVR cipher: the state in r2..r17 (s[0..15], column-major as above), the round keys read
// through Y, the S-box through Z (lpm), SubBytes+ShiftRows fused (a register rotation per row),
// MixColumns with a branch-free xtime (lsl; sbc m,m; andi m,0x1b; eor: 4 cycles whatever the
// byte), AddRoundKey.  No branch and no address depends on a secret except the S-box index, and
// lpm takes 3 cycles whatever the address (no cache): constant time.  ~2 900 cycles a block
// against the portable C's 6 456 (tools/auth_bench.cpp, `make -C firmware cycles`), and smaller.
// Checked on the AVR against FIPS-197/RFC 4493 and against aes128_encrypt_portable over a chain
// of blocks (auth_bench: vectors_failed, aes_asm_mismatch).
#define DAFTC_AES_SB(d, s) \
    "movw r30, r22\n\t" "add r30, " s "\n\t" "adc r31, __zero_reg__\n\t" "lpm " d ", Z\n\t"
// state byte d ^= next round-key byte
#define DAFTC_AES_ARK(d) "ld __tmp_reg__, Y+\n\t" "eor " d ", __tmp_reg__\n\t"
#define DAFTC_AES_LOAD(d) "ld " d ", X+\n\t" DAFTC_AES_ARK(d)
// x ^= all ^ xtime(x ^ y)  (all = r18, scratch r19/r20)
#define DAFTC_AES_MIX1(x, y) \
    "mov r19, " x "\n\t" "eor r19, " y "\n\t" "lsl r19\n\t" "sbc r20, r20\n\t" \
    "andi r20, 0x1b\n\t" "eor r19, r20\n\t" "eor " x ", r18\n\t" "eor " x ", r19\n\t"
#define DAFTC_AES_MIXCOL(a0, a1, a2, a3) \
    "mov r18, " a0 "\n\t" "eor r18, " a1 "\n\t" "eor r18, " a2 "\n\t" "eor r18, " a3 "\n\t" \
    "mov r21, " a0 "\n\t" DAFTC_AES_MIX1(a0, a1) DAFTC_AES_MIX1(a1, a2) DAFTC_AES_MIX1(a2, a3) \
    DAFTC_AES_MIX1(a3, "r21")

__attribute__((noinline)) void aes128_encrypt(const Aes128* aes, const uint8_t* in, uint8_t* out) {
    register const uint8_t* x asm("r26") = in;
    register const uint8_t* y asm("r28") = aes->round_keys;
    register const uint8_t* sbox_p asm("r22") = SBOX;
    register uint8_t* o asm("r24") = out;
    asm volatile(
        // state = in ^ round key 0
        DAFTC_AES_LOAD("r2") DAFTC_AES_LOAD("r3") DAFTC_AES_LOAD("r4") DAFTC_AES_LOAD("r5")
        DAFTC_AES_LOAD("r6") DAFTC_AES_LOAD("r7") DAFTC_AES_LOAD("r8") DAFTC_AES_LOAD("r9")
        DAFTC_AES_LOAD("r10") DAFTC_AES_LOAD("r11") DAFTC_AES_LOAD("r12") DAFTC_AES_LOAD("r13")
        DAFTC_AES_LOAD("r14") DAFTC_AES_LOAD("r15") DAFTC_AES_LOAD("r16") DAFTC_AES_LOAD("r17")
        "ldi r26, 10\n\t"  // rounds left (X is free now)
        "1:\n\t"
        // SubBytes + ShiftRows: row r moves r columns left
        DAFTC_AES_SB("r2", "r2") DAFTC_AES_SB("r6", "r6") DAFTC_AES_SB("r10", "r10")
        DAFTC_AES_SB("r14", "r14")
        "mov __tmp_reg__, r3\n\t" DAFTC_AES_SB("r3", "r7") DAFTC_AES_SB("r7", "r11")
        DAFTC_AES_SB("r11", "r15") DAFTC_AES_SB("r15", "__tmp_reg__")
        "mov __tmp_reg__, r4\n\t" DAFTC_AES_SB("r4", "r12") DAFTC_AES_SB("r12", "__tmp_reg__")
        "mov __tmp_reg__, r8\n\t" DAFTC_AES_SB("r8", "r16") DAFTC_AES_SB("r16", "__tmp_reg__")
        "mov __tmp_reg__, r5\n\t" DAFTC_AES_SB("r5", "r17") DAFTC_AES_SB("r17", "r13")
        DAFTC_AES_SB("r13", "r9") DAFTC_AES_SB("r9", "__tmp_reg__")
        "dec r26\n\t"
        "brne 4f\n\t"
        "rjmp 2f\n\t"  // the last round has no MixColumns
        "4:\n\t"
        DAFTC_AES_MIXCOL("r2", "r3", "r4", "r5") DAFTC_AES_MIXCOL("r6", "r7", "r8", "r9")
        DAFTC_AES_MIXCOL("r10", "r11", "r12", "r13") DAFTC_AES_MIXCOL("r14", "r15", "r16", "r17")
        "2:\n\t"
        DAFTC_AES_ARK("r2") DAFTC_AES_ARK("r3") DAFTC_AES_ARK("r4") DAFTC_AES_ARK("r5")
        DAFTC_AES_ARK("r6") DAFTC_AES_ARK("r7") DAFTC_AES_ARK("r8") DAFTC_AES_ARK("r9")
        DAFTC_AES_ARK("r10") DAFTC_AES_ARK("r11") DAFTC_AES_ARK("r12") DAFTC_AES_ARK("r13")
        DAFTC_AES_ARK("r14") DAFTC_AES_ARK("r15") DAFTC_AES_ARK("r16") DAFTC_AES_ARK("r17")
        "tst r26\n\t"
        "breq 3f\n\t"
        "rjmp 1b\n\t"
        "3:\n\t"
        "movw r26, %[o]\n\t"
        "st X+, r2\n\t" "st X+, r3\n\t" "st X+, r4\n\t" "st X+, r5\n\t"
        "st X+, r6\n\t" "st X+, r7\n\t" "st X+, r8\n\t" "st X+, r9\n\t"
        "st X+, r10\n\t" "st X+, r11\n\t" "st X+, r12\n\t" "st X+, r13\n\t"
        "st X+, r14\n\t" "st X+, r15\n\t" "st X+, r16\n\t" "st X+, r17\n\t"
        : "+r"(x), "+r"(y)
        : [o] "r"(o), "r"(sbox_p)
        : "r2", "r3", "r4", "r5", "r6", "r7", "r8", "r9", "r10", "r11", "r12", "r13", "r14",
          "r15", "r16", "r17", "r18", "r19", "r20", "r21", "r30", "r31", "memory");
}
#undef DAFTC_AES_SB
#undef DAFTC_AES_ARK
#undef DAFTC_AES_LOAD
#undef DAFTC_AES_MIX1
#undef DAFTC_AES_MIXCOL
#else
void aes128_encrypt(const Aes128* aes, const uint8_t* in, uint8_t* out) {
    aes128_encrypt_portable(aes, in, out);
}
#endif

void aes128_wipe(Aes128* aes) {
    volatile uint8_t* p = aes->round_keys;
    for (uint8_t i = 0; i < AES128_ROUND_KEYS_SIZE; ++i) p[i] = 0u;
}

}  // namespace fw
}  // namespace daftc
