/* timer_hold.c: see timer_hold.h. */
#include "timer_hold.h"

#include <string.h>

#include "sim_io.h"
#include "sim_regbit.h"

static int slot_of(const timer_hold *h, avr_io_addr_t addr)
{
	for (int i = 0; i < h->n; i++)
		if (h->reg[i] == addr)
			return i;
	return -1;
}

static void call_orig(timer_hold *h, avr_io_addr_t addr, uint8_t v)
{
	const int i = slot_of(h, addr);
	if (i >= 0 && h->orig[i])
		h->orig[i](h->avr, addr, v, h->orig_param[i]);
	else
		h->avr->data[addr] = v;
}

static int irq_enabled(avr_t *avr, const avr_timer_t *t)
{
	if (avr_regbit_get(avr, t->overflow.enable) || avr_regbit_get(avr, t->icr.enable))
		return 1;
	for (int c = 0; c < AVR_TIMER_COMP_COUNT; c++)
		if (avr_regbit_get(avr, t->comp[c].interrupt.enable))
			return 1;
	return 0;
}

/* Whether the registers as the firmware sees them select a mode simavr cannot emulate, with
 * every interrupt of the timer masked. */
static int want_hold(timer_hold *h)
{
	avr_timer_t *t = h->timer;
	const uint8_t mode = avr_regbit_get_array(h->avr, t->wgm, 4);
	return mode < 16 && t->wgm_op[mode].kind == avr_timer_wgm_none && !irq_enabled(h->avr, t);
}

static void hold_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	timer_hold *h = (timer_hold *)param;
	/* the firmware's view after this write decides */
	const uint8_t before = avr->data[addr];
	avr->data[addr] = v;
	const uint8_t real_cs = avr->data[h->cs_reg];
	const int hold = want_hold(h);
	avr->data[addr] = before;
	if (h->held)
		avr->data[h->cs_reg] = (uint8_t)(avr->data[h->cs_reg] & ~h->cs_mask);  /* simavr's belief */
	if (hold) {
		if (addr == h->cs_reg) {
			call_orig(h, addr, (uint8_t)(v & ~h->cs_mask));
		} else {
			if (!h->held)  /* stop the clock first, so the new mode does not start it */
				call_orig(h, h->cs_reg, (uint8_t)(avr->data[h->cs_reg] & ~h->cs_mask));
			call_orig(h, addr, v);
		}
		avr->data[h->cs_reg] = real_cs;
		if (!h->held)
			h->n_held++;
	} else {
		call_orig(h, addr, v);
		if (h->held && addr != h->cs_reg)
			call_orig(h, h->cs_reg, real_cs);  /* the clock runs again, as configured */
	}
	h->held = hold;
}

static void wrap(timer_hold *h, avr_io_addr_t addr)
{
	if (!addr || slot_of(h, addr) >= 0 || h->n >= TIMER_HOLD_MAX_REGS)
		return;
	const avr_io_addr_t io = AVR_DATA_TO_IO(addr);
	h->reg[h->n] = addr;
	h->orig[h->n] = h->avr->io[io].w.c;
	h->orig_param[h->n] = h->avr->io[io].w.param;
	h->n++;
	h->avr->io[io].w.c = hold_write;
	h->avr->io[io].w.param = h;
}

int timer_hold_attach(timer_hold *h, avr_t *avr, char name)
{
	memset(h, 0, sizeof *h);
	avr_timer_t *t = NULL;
	for (avr_io_t *p = avr->io_port; p; p = p->next)
		if (p->kind && strcmp(p->kind, "timer") == 0 && ((avr_timer_t *)p)->name == name)
			t = (avr_timer_t *)p;
	if (!t || !t->cs[0].reg)
		return -1;
	h->avr = avr;
	h->timer = t;
	h->cs_reg = t->cs[0].reg;
	for (int i = 0; i < 4; i++)
		if (t->cs[i].reg == h->cs_reg)
			h->cs_mask = (uint8_t)(h->cs_mask | (t->cs[i].mask << t->cs[i].bit));
	for (int i = 0; i < 4; i++)
		wrap(h, t->wgm[i].reg);
	wrap(h, h->cs_reg);
	wrap(h, t->overflow.enable.reg);  /* TIMSKn: enabling an interrupt releases the hold */
	return h->n > 0 ? 0 : -1;
}

void timer_hold_reset(timer_hold *h)
{
	h->held = 0;
}
