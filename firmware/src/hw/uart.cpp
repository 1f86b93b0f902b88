// uart.cpp: see uart.h.
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>

namespace {
volatile uint8_t rx_buf[daftc::fw::uart::RX_RING];
volatile uint8_t rx_head;  // written by the ISR
volatile uint8_t rx_tail;  // written by read()
volatile uint16_t rx_lost;
volatile uint8_t tx_buf[daftc::fw::uart::TX_RING];
volatile uint8_t tx_head;  // written by write()
volatile uint8_t tx_tail;  // written by the ISR
volatile uint8_t tx_sent;  // a byte went to UDR0 since the last flush()
}  // namespace

// The receive interrupt by hand (issue 14, radio schedule v2: 252 host bytes a tick, each one an
// interrupt): the C version saved r0, r1, r18, r24, r25, r30, r31 and SREG (~79 cycles a byte with
// the entry, measured from its disassembly); this one saves what it uses (r24, r25, r30, r31,
// SREG): ~60.  Same behaviour: a hardware overrun (DOR0, read before UDR0) and a byte that finds
// the ring full are each counted in rx_lost; otherwise the byte goes to rx_buf[rx_head].
ISR(USART_RX_vect, ISR_NAKED) {
    asm volatile(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r25, %[ucsra]\n\t"  // status first: reading UDR0 clears DOR0
        "lds r24, %[udr]\n\t"
        "sbrs r25, %[dor]\n\t"
        "rjmp 1f\n\t"
        "lds r30, %[lost]\n\t"  // a hardware overrun: rx_lost += 1
        "lds r31, %[lost]+1\n\t"
        "adiw r30, 1\n\t"
        "sts %[lost]+1, r31\n\t"
        "sts %[lost], r30\n\t"
        "1:\n\t"
        "lds r30, %[head]\n\t"
        "mov r25, r30\n\t"
        "inc r25\n\t"  // next = head + 1 (wraps at 256)
        "lds r31, %[tail]\n\t"
        "cp r25, r31\n\t"
        "breq 2f\n\t"
        "ldi r31, 0\n\t"  // Z = rx_buf + head
        "subi r30, lo8(-(%[buf]))\n\t"
        "sbci r31, hi8(-(%[buf]))\n\t"
        "st Z, r24\n\t"
        "sts %[head], r25\n\t"
        "rjmp 3f\n\t"
        "2:\n\t"
        "lds r30, %[lost]\n\t"  // the ring is full: the byte is lost, rx_lost += 1
        "lds r31, %[lost]+1\n\t"
        "adiw r30, 1\n\t"
        "sts %[lost]+1, r31\n\t"
        "sts %[lost], r30\n\t"
        "3:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n\t"
        :
        : [ucsra] "n"(_SFR_MEM_ADDR(UCSR0A)), [udr] "n"(_SFR_MEM_ADDR(UDR0)), [dor] "n"(DOR0),
          [head] "i"(&rx_head), [tail] "i"(&rx_tail), [lost] "i"(&rx_lost), [buf] "i"(rx_buf));
}

ISR(USART_UDRE_vect) {
    const uint8_t t = tx_tail;
    if (t == tx_head) {
        UCSR0B &= static_cast<uint8_t>(~_BV(UDRIE0));
        return;
    }
    // clear TXC (write one) before each byte, so flush() can wait for the last one to leave
    UCSR0A = static_cast<uint8_t>((UCSR0A & (_BV(U2X0) | _BV(MPCM0))) | _BV(TXC0));
    UDR0 = tx_buf[t];
    tx_tail = static_cast<uint8_t>((t + 1u) & (daftc::fw::uart::TX_RING - 1u));
    tx_sent = 1u;
}

namespace daftc {
namespace fw {
namespace uart {

void begin(uint32_t baud) {
    const uint32_t ubrr = F_CPU / 8u / baud - 1u;
    UCSR0B = 0u;
    rx_head = rx_tail = 0u;
    tx_head = tx_tail = 0u;
    rx_lost = 0u;
    tx_sent = 0u;
    // U2X before UBRR: the chip uses whatever is set when it clocks, but simavr (1.6) derives
    // its byte time once, when UBRR is written: with U2X still clear it delivered host bytes at
    // half the line rate (352 instead of 176 cycles a byte in the FIL harness).
    UCSR0A = _BV(U2X0);
    UBRR0H = static_cast<uint8_t>(ubrr >> 8);
    UBRR0L = static_cast<uint8_t>(ubrr);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

int16_t read() {
    const uint8_t t = rx_tail;
    if (t == rx_head) return -1;
    const uint8_t b = rx_buf[t];
    rx_tail = static_cast<uint8_t>(t + 1u);
    return b;
}

uint8_t peek(const uint8_t** run) {
    const uint8_t t = rx_tail;
    const uint8_t h = rx_head;  // one byte: read atomically
    if (t == h) return 0u;
    *run = const_cast<const uint8_t*>(rx_buf) + t;
    // up to the head, or to the ring's end (t > h: t >= 1, so 256 - t fits)
    return h > t ? static_cast<uint8_t>(h - t) : static_cast<uint8_t>(0u - t);
}

void consume(uint8_t k) { rx_tail = static_cast<uint8_t>(rx_tail + k); }

uint8_t tx_free() {
    return static_cast<uint8_t>((tx_tail - tx_head - 1u) & (TX_RING - 1u));
}

uint16_t available() { return static_cast<uint8_t>(rx_head - rx_tail); }

size_t write(const uint8_t* data, size_t len) {
    for (size_t i = 0; i < len; ++i) {
        const uint8_t h = tx_head;
        const uint8_t next = static_cast<uint8_t>((h + 1u) & (TX_RING - 1u));
        while (next == tx_tail) {
            UCSR0B |= _BV(UDRIE0);
            if ((SREG & _BV(SREG_I)) == 0u && (UCSR0A & _BV(UDRE0)) != 0u) {
                // interrupts off (never in this firmware's loop): move one byte by hand
                const uint8_t t = tx_tail;
                UCSR0A = static_cast<uint8_t>((UCSR0A & (_BV(U2X0) | _BV(MPCM0))) | _BV(TXC0));
                UDR0 = tx_buf[t];
                tx_tail = static_cast<uint8_t>((t + 1u) & (TX_RING - 1u));
                tx_sent = 1u;
            }
        }
        tx_buf[h] = data[i];
        tx_head = next;
    }
    UCSR0B |= _BV(UDRIE0);
    return len;
}

uint16_t take_overruns() {
    const uint8_t sreg = SREG;
    cli();
    const uint16_t n = rx_lost;
    rx_lost = 0u;
    SREG = sreg;
    return n;
}

void flush() {
    while (tx_head != tx_tail) {
    }
    if (tx_sent != 0u) {
        while ((UCSR0A & _BV(TXC0)) == 0u) {
        }
    }
    tx_sent = 0u;
}

}  // namespace uart
}  // namespace fw
}  // namespace daftc
