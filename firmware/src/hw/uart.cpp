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

ISR(USART_RX_vect) {
    const uint8_t status = UCSR0A;
    const uint8_t b = UDR0;
    if ((status & _BV(DOR0)) != 0u) rx_lost = static_cast<uint16_t>(rx_lost + 1u);
    const uint8_t next = static_cast<uint8_t>(rx_head + 1u);
    if (next == rx_tail) {
        rx_lost = static_cast<uint16_t>(rx_lost + 1u);
    } else {
        rx_buf[rx_head] = b;
        rx_head = next;
    }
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
