/* simavr_run.c: runs a firmware ELF in simavr (ATmega328P, 16 MHz) for a number of cycles,
 * feeds bytes to its USART0 and records what it sends, then reports what the tests check:
 *
 *   simavr_run FIRMWARE.elf CYCLES HEAP_START INPUT_FILE OUTPUT_FILE
 *
 * INPUT_FILE's bytes are offered to the UART from cycle 1 600 000 (100 ms, after boot), one per
 * 200 cycles while the UART's receive FIFO accepts them (XON).  Everything the firmware
 * transmits goes to OUTPUT_FILE.  At the end it prints one line of key=value pairs:
 *   ubrr=<UBRR0>  u2x=<U2X0>  out=<bytes sent>  stack_used=<bytes>  portb=.. portc=.. portd=..
 *   ddrb=.. ddrc=.. ddrd=..  state=<simavr cpu state>
 * stack_used comes from the canary boot.cpp paints from HEAP_START (the __heap_start symbol,
 * passed in by the caller) up to the initial stack pointer: RAMEND - lowest overwritten byte.
 * Deterministic: input is injected at cycle numbers, never on wall-clock time.  Part of the
 * firmware tests; issue 7 owns the full firmware-in-the-loop harness.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>

static FILE *g_out;
static unsigned long g_out_n;
static int g_xon = 1;

static void on_output(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq;
    (void)param;
    fputc((int)(value & 0xFF), g_out);
    ++g_out_n;
}
static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value; (void)param;
    g_xon = 1;
}
static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)value; (void)param;
    g_xon = 0;
}
static void no_sleep(struct avr_t *avr, avr_cycle_count_t how_long) {
    (void)avr;
    (void)how_long;
}

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: %s FIRMWARE.elf CYCLES HEAP_START INPUT OUTPUT\n", argv[0]);
        return 2;
    }
    const unsigned long long cycles = strtoull(argv[2], NULL, 0);
    const unsigned long heap_start = strtoul(argv[3], NULL, 0);
    FILE *in = fopen(argv[4], "rb");
    g_out = fopen(argv[5], "wb");
    if (in == NULL || g_out == NULL) {
        perror("open");
        return 2;
    }
    static uint8_t input[65536];
    const size_t n_in = fread(input, 1, sizeof input, in);
    fclose(in);

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    avr_t *avr = avr_make_mcu_by_name("atmega328p");
    if (avr == NULL) return 2;
    avr_init(avr);
    fw.frequency = 16000000;
    avr->frequency = 16000000;
    avr_load_firmware(avr, &fw);
    avr->sleep = no_sleep;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_output, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);
    avr_irq_t *uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);

    size_t next = 0;
    avr_cycle_count_t next_feed = 1600000;
    int state = cpu_Running;
    while (avr->cycle < cycles) {
        state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) break;
        if (next < n_in && avr->cycle >= next_feed && g_xon) {
            avr_raise_irq(uart_in, input[next++]);
            next_feed = avr->cycle + 200;
        }
    }
    fclose(g_out);

    const unsigned ramend = 0x8FF;
    unsigned long p = heap_start;
    while (p <= ramend && avr->data[p] == 0xA5) ++p;
    const unsigned long stack_used = ramend + 1 - p;
    printf("ubrr=%u u2x=%u out=%lu fed=%lu stack_used=%lu portb=0x%02x portc=0x%02x "
           "portd=0x%02x ddrb=0x%02x ddrc=0x%02x ddrd=0x%02x ocr0a=%u ocr0b=%u state=%d\n",
           (unsigned)(avr->data[0xC4] | (avr->data[0xC5] << 8)), (unsigned)((avr->data[0xC0] >> 1) & 1),
           g_out_n, (unsigned long)next, stack_used, avr->data[0x25], avr->data[0x28],
           avr->data[0x2B], avr->data[0x24], avr->data[0x27], avr->data[0x2A], avr->data[0x47],
           avr->data[0x48], state);
    return 0;
}
