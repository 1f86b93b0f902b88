// uart.h: the gateway's USART0 driver (interrupt-driven rings, exact overrun counts).
//
// Used instead of the core's HardwareSerial, which cost ~240 cycles per byte sent in the cycle
// benchmark (Print's virtual per-byte write, modulo ring arithmetic, its ISR) -- 3-6 ms of CPU
// per 10 ms tick at 12 robots.  Here a byte costs ~10 cycles to queue or fetch plus ~35 in the
// ISR.  The receive ISR also counts what HardwareSerial drops silently: bytes lost to a full
// ring and hardware overruns (DOR0).
//
//   RX ring 256 bytes (255 usable): one tick of host traffic for 12 robots (firmware/README.md).
//   TX ring 128 bytes (127 usable): write() waits for room only when it is full.  Radio
//   schedule v2 relays a 36-byte TELEMETRY_V2 every 360 us slot while the line needs 360 us
//   (396 in simavr, 11-bit bytes) per frame: the backlog of a 16-slot window (~2 frames) and the
//   tick's LINK_STATS fit, so the window's loop never waits in write() (it did with 64).
#ifndef DAFTC_FW_UART_H
#define DAFTC_FW_UART_H

#include <stddef.h>
#include <stdint.h>

namespace daftc {
namespace fw {
namespace uart {

constexpr uint16_t RX_RING = 256u;  // must be 256: the indices are uint8_t and wrap by themselves
constexpr uint8_t TX_RING = 128u;   // a power of two

// 8N1 with U2X; baud must divide F_CPU / 8 exactly (1 Mbaud: UBRR0 = 1 at 16 MHz).
void begin(uint32_t baud);
int16_t read();                               // -1 when nothing is waiting
// The received bytes waiting, in place: a contiguous run of the ring (up to its end), 0 if none.
// The ISR writes only past them, so they stay valid until consume(k) drops the first k.
uint8_t peek(const uint8_t** run);
void consume(uint8_t k);
uint8_t tx_free();  // bytes write() queues without waiting
size_t write(const uint8_t* data, size_t len);  // queues all of it (waits while the ring is full)
uint16_t available();
uint16_t take_overruns();                     // bytes lost since the last call (ring full + DOR)
void flush();                                 // waits until everything queued has been sent

}  // namespace uart
}  // namespace fw
}  // namespace daftc

#endif  // DAFTC_FW_UART_H
