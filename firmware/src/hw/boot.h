// boot.h: reset cause, watchdog and stack canary (AVR only).
//
// boot.cpp runs two hooks before the C runtime (no stack frame, before .data/.bss set-up):
//   .init1  saves r2, where optiboot passes MCUSR after it has cleared the register itself;
//   .init3  (robot) drives every motor pin low as an output, the earliest point where C code may
//           run; until then the pins are inputs and the TB6612FNG's internal pull-downs hold the
//           bridge off, so the motors are off from the first instruction;
//           reads MCUSR (or the r2 copy when a bootloader cleared it), clears it, disables the
//           watchdog (after a watchdog reset it stays armed with a 15 ms timeout and would loop),
//           and paints the free RAM between the end of .bss/.noinit and the stack with a canary.
#ifndef DAFTC_FW_BOOT_H
#define DAFTC_FW_BOOT_H

#include <stdint.h>

namespace daftc {
namespace fw {

// MCUSR as it was at reset (PORF, EXTRF, BORF, WDRF bits).
uint8_t boot_reset_flags();
// TELEMETRY_STATUS_WATCHDOG_RESET / TELEMETRY_STATUS_BROWNOUT_RESET from the reset flags.
uint8_t boot_reset_status();
// Arms the watchdog (250 ms); kick it from loop().
void watchdog_start();
void watchdog_kick();
// Bytes between the end of static RAM and the deepest stack use so far (canary still intact).
uint16_t stack_unused_bytes();
// False once the stack has reached the last bytes above static RAM.
bool stack_canary_ok();

constexpr uint8_t STACK_CANARY = 0xA5u;
constexpr uint8_t STACK_GUARD_BYTES = 4u;

}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_BOOT_H
