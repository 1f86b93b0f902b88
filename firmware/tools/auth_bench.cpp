// auth_bench.cpp: an AVR program that runs the authentication code (src/logic/aes128, cmac, auth)
// in simavr (`make cycles`, tools/measure_cycles.sh): first the published vectors (FIPS-197,
// RFC 4493: the same tables as the host tests, tests/auth_vectors.h), then the CPU cycles of
// each step, as "<figure> robots=0 cycles=<count>" lines:
//   vectors_checked / vectors_failed   how many vectors ran on the AVR, how many did not match
//   aes128_init, aes128_block, cmac_init (expansion + K1/K2), auth_tag_24 (the tag of a 24-byte
//   unit: 30 MAC bytes = 2 blocks), auth_seal_24, auth_open_24 (reconstruct + tag + compare +
//   window), auth_open_forged_24 (a unit with a wrong tag), auth_open_command_unit_8 (radio v2's
//   command unit: 8 bytes + trailer, one AES block), ct_equal_4
//   auth_endpoint_ram (sizeof AuthEndpoint, bytes), stack_unused_bytes
//   aes128_block_portable: the portable C cipher's block on the AVR (the assembly's A/B, same run)
//   aes_asm_checked / aes_asm_mismatch: the AVR assembly cipher against the portable C one over
//   chains of blocks under varied keys (out != in and in place), blocks compared / not equal
// Cycles come from Timer1 at clk/8 (8-cycle steps), as in cycle_bench.cpp.
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/sleep.h>
#include <string.h>

#include "aes128.h"
#include "auth.h"
#include "auth_eeprom.h"
#include "auth_vectors.h"
#include "boot.h"
#include "cmac.h"
#include "bench_print.h"
#include "uart.h"

using namespace daftc::fw;

namespace {

inline uint16_t t1() { return TCNT1; }

using bench_out::print_str;
using bench_out::print_u32;

void print_line(const char* what, uint32_t value) {
    print_str(what);
    print_str(" robots=0 cycles=");
    print_u32(value);
    print_str("\n");
    uart::flush();
}

// The vectors are copied out of the tables the host tests use; the tables themselves sit in RAM
// here (.data), which this program can afford.
uint8_t g_checked = 0, g_failed = 0;

void expect(const uint8_t* got, const uint8_t* want, uint8_t n) {
    ++g_checked;
    if (memcmp(got, want, n) != 0) ++g_failed;
}

// RAM is tight here (the UART rings, two endpoints, the vector tables in .data): the CMAC key of
// the vectors and the figures lives on the stack of the phase that uses it; its expanded key also
// serves the bare AES figures.
#define g_aes (g_key.aes)
AuthEndpoint g_host;
AuthEndpoint g_robot;

__attribute__((noinline)) void run_vectors() {
    Cmac g_key;
    for (uint8_t v = 0; v < 2u; ++v) {
        aes128_init(&g_aes, authvec::AES_VECTORS[v].key);
        uint8_t out[16];
        aes128_encrypt(&g_aes, authvec::AES_VECTORS[v].plain, out);
        expect(out, authvec::AES_VECTORS[v].cipher, 16);
    }
    cmac_init(&g_key, authvec::CMAC_KEY);
    expect(g_key.k1, authvec::CMAC_K1, 16);
    expect(g_key.k2, authvec::CMAC_K2, 16);
    for (uint8_t v = 0; v < 4u; ++v) {
        uint8_t mac[16];
        cmac(&g_key, authvec::CMAC_MSG, authvec::CMAC_VECTORS[v].len, mac);
        expect(mac, authvec::CMAC_VECTORS[v].mac, 16);
    }
}

__attribute__((noinline)) void run_costs() {
    Cmac g_key;
    uint16_t a = t1();
    aes128_init(&g_aes, authvec::CMAC_KEY);
    uint16_t b = t1();
    print_line("aes128_init", static_cast<uint16_t>(b - a) * 8UL);
    uint8_t block[16] = {0};
    a = t1();
    aes128_encrypt(&g_aes, block, block);
    b = t1();
    print_line("aes128_block", static_cast<uint16_t>(b - a) * 8UL);
    a = t1();
    aes128_encrypt_portable(&g_aes, block, block);
    b = t1();
    print_line("aes128_block_portable", static_cast<uint16_t>(b - a) * 8UL);
    a = t1();
    cmac_init(&g_key, authvec::CMAC_KEY);
    b = t1();
    print_line("cmac_init", static_cast<uint16_t>(b - a) * 8UL);
    uint8_t unit[32];
    for (uint8_t i = 0; i < 24u; ++i) unit[i] = static_cast<uint8_t>(i * 11u);
    uint8_t tag[AUTH_TAG_SIZE];
    a = t1();
    auth_tag(&g_key, AUTH_DIR_HOST_TO_ROBOT, 3u, 0x00012345UL, unit, 24u, tag);
    b = t1();
    print_line("auth_tag_24", static_cast<uint16_t>(b - a) * 8UL);
    g_host.begin(authvec::CMAC_KEY, 3u, AUTH_ROLE_HOST, 1000u, 1000u);
    g_robot.begin(authvec::CMAC_KEY, 3u, AUTH_ROLE_ROBOT, 1000u, 1000u);
    a = t1();
    const uint8_t n = auth_seal(g_host, unit, 24u, sizeof unit);
    b = t1();
    print_line("auth_seal_24", static_cast<uint16_t>(b - a) * 8UL);
    uint8_t forged[32];
    memcpy(forged, unit, sizeof forged);
    forged[29] ^= 0x80u;
    uint8_t len = 0;
    a = t1();
    const AuthStatus st = auth_open(g_robot, unit, n, &len);
    b = t1();
    print_line("auth_open_24", static_cast<uint16_t>(b - a) * 8UL);
    ++g_checked;
    if (st != AUTH_OK || len != 24u) ++g_failed;
    a = t1();
    const AuthStatus bad = auth_open(g_robot, forged, n, &len);
    b = t1();
    print_line("auth_open_forged_24", static_cast<uint16_t>(b - a) * 8UL);
    ++g_checked;
    if (bad != AUTH_BAD_TAG || g_robot.counters().opened != 1u) ++g_failed;
    // radio v2's command unit: 8 bytes + trailer, so the MAC input (6 + 8 bytes) is one block
    uint8_t cmd[16];
    for (uint8_t i = 0; i < 8u; ++i) cmd[i] = static_cast<uint8_t>(i + 1u);
    const uint8_t m = auth_seal(g_host, cmd, 8u, sizeof cmd);
    a = t1();
    const AuthStatus st8 = auth_open(g_robot, cmd, m, &len);
    b = t1();
    print_line("auth_open_command_unit_8", static_cast<uint16_t>(b - a) * 8UL);
    ++g_checked;
    if (st8 != AUTH_OK || len != 8u) ++g_failed;
    a = t1();
    const bool eq = ct_equal(tag, tag, AUTH_TAG_SIZE);
    b = t1();
    if (eq) print_line("ct_equal_4", static_cast<uint16_t>(b - a) * 8UL);
}

// The assembly cipher (aes128_encrypt on the AVR) against the portable C (aes128_encrypt_portable)
// on the chip: 16 keys, each a chain of 16 blocks (the next plaintext = the last ciphertext, so
// every byte value meets the S-box), out != in for one cipher and in place for the other.
uint16_t g_asm_checked = 0, g_asm_mismatch = 0;

__attribute__((noinline)) void run_asm_vs_portable() {
    Cmac g_key;
    uint8_t key[16], p[16], c[16];
    for (uint8_t i = 0; i < 16u; ++i) p[i] = static_cast<uint8_t>(0xA5u ^ (i * 29u));
    for (uint8_t k = 0; k < 16u; ++k) {
        for (uint8_t i = 0; i < 16u; ++i) key[i] = static_cast<uint8_t>(k * 37u + i * 101u + (k ^ i));
        aes128_init(&g_aes, key);
        for (uint8_t n = 0; n < 16u; ++n) {
            aes128_encrypt(&g_aes, p, c);
            aes128_encrypt_portable(&g_aes, p, p);
            ++g_asm_checked;
            if (memcmp(p, c, 16) != 0) ++g_asm_mismatch;
        }
    }
}

uint8_t g_ee_checked = 0, g_ee_failed = 0;

void ee_expect(bool ok) {
    ++g_ee_checked;
    if (!ok) ++g_ee_failed;
}

// Runs the reservation writes to completion; returns the time they took (us).
uint32_t persist(AuthEndpoint* ep) {
    const uint32_t t0 = micros();
    uint16_t guard = 0u;
    while (auth_eeprom_service(ep) && ++guard < 60000u) {
    }
    return micros() - t0;
}

// The robot's EEPROM in simavr: an image as `daftc keys eeprom` writes it, the boot, the
// reservation written slot by slot, a reboot, a torn slot, a torn key.
__attribute__((noinline)) void run_eeprom() {
    uint8_t kcv[AUTH_KCV_SIZE];
    auth_key_check_value(authvec::CMAC_KEY, kcv);
    uint8_t slot[AUTH_SLOT_SIZE];
    auth_slot_encode(0u, slot);
    eeprom_write_byte(reinterpret_cast<uint8_t*>(0), 3u);
    eeprom_write_block(authvec::CMAC_KEY, reinterpret_cast<void*>(AUTH_EEPROM_KEY), 16u);
    eeprom_write_block(kcv, reinterpret_cast<void*>(AUTH_EEPROM_KCV), AUTH_KCV_SIZE);
    for (uint8_t i = 0; i < AUTH_SLOT_COUNT * AUTH_SLOT_SIZE; ++i) {
        eeprom_write_byte(reinterpret_cast<uint8_t*>(AUTH_EEPROM_SLOTS + i), 0xFFu);
    }
    eeprom_write_block(slot, reinterpret_cast<void*>(AUTH_EEPROM_SLOTS), AUTH_SLOT_SIZE);
    // boot 1: S = 0 -> counters from 0, reservation 2^15 written into slot 1
    ee_expect(auth_eeprom_begin(&g_robot, 3u));
    uint8_t unit[32] = {1, 2, 3};
    ee_expect(auth_seal(g_robot, unit, 3u, sizeof unit) == 0u);  // not before it is persisted
    const uint32_t us = persist(&g_robot);
    print_line("eeprom_reservation_write_us", us);
    uint32_t s1 = 0u;
    uint8_t raw[AUTH_SLOT_SIZE];
    eeprom_read_block(raw, reinterpret_cast<const void*>(AUTH_EEPROM_SLOTS + AUTH_SLOT_SIZE),
                      AUTH_SLOT_SIZE);
    ee_expect(auth_slot_decode(raw, &s1) && s1 == AUTH_RESERVE_BLOCK);
    ee_expect(auth_seal(g_robot, unit, 3u, sizeof unit) == 9u && g_robot.last_counter() == 0u);
    // boot 2 (a reboot): counters from 2^15, the next reservation into slot 2
    ee_expect(auth_eeprom_begin(&g_robot, 3u) && g_robot.tx_next() == AUTH_RESERVE_BLOCK);
    (void)persist(&g_robot);
    ee_expect(auth_seal(g_robot, unit, 3u, sizeof unit) == 9u &&
              g_robot.last_counter() == AUTH_RESERVE_BLOCK);
    // a torn slot 2 (power lost mid-write): boot 3 falls back to slot 1 and rewrites slot 2
    eeprom_write_byte(reinterpret_cast<uint8_t*>(AUTH_EEPROM_SLOTS + 2 * AUTH_SLOT_SIZE + 1), 0x5Au);
    ee_expect(auth_eeprom_begin(&g_robot, 3u) && g_robot.tx_next() == AUTH_RESERVE_BLOCK);
    (void)persist(&g_robot);
    uint32_t s2 = 0u;
    eeprom_read_block(raw, reinterpret_cast<const void*>(AUTH_EEPROM_SLOTS + 2 * AUTH_SLOT_SIZE),
                      AUTH_SLOT_SIZE);
    ee_expect(auth_slot_decode(raw, &s2) && s2 == 2u * AUTH_RESERVE_BLOCK);
    // a torn key: refused, the endpoint seals nothing
    eeprom_write_byte(reinterpret_cast<uint8_t*>(AUTH_EEPROM_KEY + 5), 0x00u);
    ee_expect(!auth_eeprom_begin(&g_robot, 3u) && !g_robot.has_key());
    ee_expect(auth_seal(g_robot, unit, 3u, sizeof unit) == 0u);
}

}  // namespace

void setup() {
    uart::begin(1000000UL);
    TCCR1A = 0;
    TCCR1B = _BV(CS11);  // clk/8, free running
    run_vectors();
    run_costs();
    run_asm_vs_portable();
    run_eeprom();
    print_line("eeprom_checked", g_ee_checked);
    print_line("eeprom_failed", g_ee_failed);
    print_line("vectors_checked", g_checked);
    print_line("vectors_failed", g_failed);
    print_line("aes_asm_checked", g_asm_checked);
    print_line("aes_asm_mismatch", g_asm_mismatch);
    print_line("auth_endpoint_ram", sizeof(AuthEndpoint));
    print_line("stack_unused_bytes", stack_unused_bytes());
    print_str("done\n");
    uart::flush();
    cli();
    sleep_enable();
    sleep_cpu();
}

void loop() {}
