// boot.cpp: see boot.h.
#include "boot.h"

#include <avr/io.h>
#include <avr/wdt.h>

#include "daftc_protocol.h"
#include "pins.h"

extern "C" {
// .noinit: written before .bss is cleared, so it must live outside .bss.
uint8_t daftc_boot_mcusr __attribute__((section(".noinit")));
uint8_t daftc_boot_r2 __attribute__((section(".noinit")));
extern uint8_t __heap_start;  // first byte after .bss and .noinit (linker script)

void daftc_boot_init1(void) __attribute__((naked, used, section(".init1")));
void daftc_boot_init1(void) {
    __asm__ __volatile__("sts %0, r2" : : "i"(&daftc_boot_r2) : "memory");
}

void daftc_boot_init3(void) __attribute__((naked, used, section(".init3")));
void daftc_boot_init3(void) {
#ifdef DAFTC_ROBOT
    PORTD &= static_cast<uint8_t>(~MOTOR_PORTD_MASK);
    PORTC &= static_cast<uint8_t>(~MOTOR_PORTC_MASK);
    PORTB &= static_cast<uint8_t>(~MOTOR_PORTB_MASK);
    DDRD |= MOTOR_PORTD_MASK;
    DDRC |= MOTOR_PORTC_MASK;
    DDRB |= MOTOR_PORTB_MASK;
#endif
    uint8_t flags = MCUSR;
    MCUSR = 0u;  // WDRF must be clear before WDE can be cleared
    wdt_disable();
    if (flags == 0u) flags = static_cast<uint8_t>(daftc_boot_r2 & 0x0Fu);  // optiboot's copy
    daftc_boot_mcusr = flags;
    uint8_t* p = &__heap_start;
    uint8_t* const top = reinterpret_cast<uint8_t*>(SP - 8u);
    while (p < top) *p++ = daftc::fw::STACK_CANARY;
}
}  // extern "C"

namespace daftc {
namespace fw {

uint8_t boot_reset_flags() { return daftc_boot_mcusr; }

uint8_t boot_reset_status() {
    uint8_t s = 0u;
    if ((daftc_boot_mcusr & _BV(WDRF)) != 0u) s |= TELEMETRY_STATUS_WATCHDOG_RESET;
    if ((daftc_boot_mcusr & _BV(BORF)) != 0u) s |= TELEMETRY_STATUS_BROWNOUT_RESET;
    return s;
}

void watchdog_start() { wdt_enable(WDTO_250MS); }
void watchdog_kick() { wdt_reset(); }

uint16_t stack_unused_bytes() {
    const uint8_t* p = &__heap_start;
    const uint8_t* const top = reinterpret_cast<const uint8_t*>(RAMEND);
    uint16_t n = 0u;
    while (p < top && *p == STACK_CANARY) {
        ++p;
        ++n;
    }
    return n;
}

bool stack_canary_ok() {
    const uint8_t* p = &__heap_start;
    for (uint8_t i = 0; i < STACK_GUARD_BYTES; ++i) {
        if (p[i] != STACK_CANARY) return false;
    }
    return true;
}

}  // namespace fw
}  // namespace daftc
