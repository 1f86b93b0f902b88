/* timer_hold.h: keep simavr from "running" a timer in a mode it does not emulate.
 *
 * simavr 1.6 has no phase-correct PWM (WGM 1-3, 8-11 on Timer1, 1 and 5 on Timer2).  In such a
 * mode it still starts the timer, with a period of (0 + 1) * prescaler cycles: with Arduino's
 * init() (Timer1 and Timer2 phase-correct, prescaler 64) every MCU took an overflow callback
 * and a compare update every 64 cycles on each of the two timers, about a fifth of the
 * harness's time, for a count no firmware here reads (TCNT1/2, TIFR1/2 are never accessed and
 * TIMSK1/2 stay 0; pins 3, 9, 10, 11 are not used as PWM).
 *
 * timer_hold_attach wraps simavr's write handlers of the timer's control registers (and of
 * its interrupt-mask register): while the mode is one simavr cannot emulate and none of the
 * timer's interrupts is enabled, simavr is told the clock is off (its timers are cancelled)
 * and the register keeps, as the firmware sees it, the value written.  A timer in any mode
 * simavr does emulate, or with an interrupt enabled, runs exactly as before.
 */
#ifndef FIL_TIMER_HOLD_H
#define FIL_TIMER_HOLD_H

#include <stdint.h>

#include "avr_timer.h"
#include "sim_avr.h"

#define TIMER_HOLD_MAX_REGS 4

typedef struct timer_hold {
	avr_t *avr;
	avr_timer_t *timer;
	avr_io_addr_t cs_reg;     /* data address of the clock-select register */
	uint8_t cs_mask;          /* its clock-select bits */
	int held;                 /* simavr believes the clock is off; the register says otherwise */
	int n;
	avr_io_addr_t reg[TIMER_HOLD_MAX_REGS];
	avr_io_write_t orig[TIMER_HOLD_MAX_REGS];
	void *orig_param[TIMER_HOLD_MAX_REGS];
	uint32_t n_held;          /* times a configuration was held (for the log) */
} timer_hold;

/* Finds timer `name` ('1', '2', ...) and wraps its registers; 0, or -1 if there is no such timer. */
int timer_hold_attach(timer_hold *h, avr_t *avr, char name);
/* After an MCU reset (simavr reset its timer and the registers are 0). */
void timer_hold_reset(timer_hold *h);

#endif
