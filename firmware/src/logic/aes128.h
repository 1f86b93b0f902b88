// aes128.h: AES-128 block encryption (FIPS-197), written for the robot's ATmega328P.
//
// Hand-written because no AVR AES library is packaged for this toolchain (Debian's avr-libc has
// none, and the Arduino core none either); the host side uses pyca `cryptography` instead.  Only
// the forward cipher is needed: CMAC (cmac.h) never decrypts.
//
// No heap, fixed buffers.  The S-box (256 B) lives in flash on the AVR (DAFTC_PROGMEM /
// DAFTC_READ_SBOX: PROGMEM + pgm_read_byte there, a plain const table on the host).  The expanded
// key (176 B) is kept in RAM: one expansion per key at boot, then ~no key work per block.
//
// Timing: the ATmega328P has no data cache, so a table lookup costs the same whatever its index:
// the cipher runs in constant time on the AVR.  On a host CPU the S-box lookups are cache-timing
// dependent; the host build is for tests and the emulator only (the real host uses pyca).
#ifndef DAFTC_FW_AES128_H
#define DAFTC_FW_AES128_H

#include <stdint.h>

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define DAFTC_PROGMEM PROGMEM
#define DAFTC_READ_SBOX(table, i) pgm_read_byte(&(table)[(i)])
#else
#define DAFTC_PROGMEM
#define DAFTC_READ_SBOX(table, i) ((table)[(i)])
#endif

namespace daftc {
namespace fw {

constexpr uint8_t AES128_KEY_SIZE = 16u;
constexpr uint8_t AES128_BLOCK_SIZE = 16u;
constexpr uint8_t AES128_ROUND_KEYS_SIZE = 176u;  // 11 round keys of 16 bytes

struct Aes128 {
    uint8_t round_keys[AES128_ROUND_KEYS_SIZE];
};

// Expands key (16 bytes) into aes.
void aes128_init(Aes128* aes, const uint8_t* key);
// Encrypts one 16-byte block; in and out may be the same buffer.  On the AVR this is the
// hand-scheduled assembly round code (aes128.cpp); elsewhere the portable C below.
void aes128_encrypt(const Aes128* aes, const uint8_t* in, uint8_t* out);
// The same cipher in portable C (the host builds' aes128_encrypt, and the AVR's reference:
// tools/auth_bench.cpp checks the assembly against it on the chip).
void aes128_encrypt_portable(const Aes128* aes, const uint8_t* in, uint8_t* out);
// Overwrites the expanded key with zeros (a key that is no longer used).
void aes128_wipe(Aes128* aes);

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_AES128_H
