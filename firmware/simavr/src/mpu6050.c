/* mpu6050.c: see mpu6050.h. */
#include "mpu6050.h"

#include <string.h>

#include "avr_twi.h"
#include "sim_io.h"

#define MPU_ADDR 0x68

static void twi_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	mpu6050 *m = (mpu6050 *)param;
	avr_twi_msg_irq_t v;
	v.u.v = value;
	if (v.u.twi.msg & TWI_COND_STOP) {
		m->selected = 0;
		m->index = 0;
	}
	if (v.u.twi.msg & TWI_COND_START) {
		m->selected = 0;
		m->index = 0;
		if ((v.u.twi.addr >> 1) == MPU_ADDR) {
			m->selected = v.u.twi.addr;
			avr_raise_irq(m->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, m->selected, 1));
		}
	}
	if (!m->selected)
		return;
	if (v.u.twi.msg & TWI_COND_WRITE) {
		avr_raise_irq(m->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, m->selected, 1));
		if (m->index == 0) {
			m->ptr = v.u.twi.data & 0x7F;
		} else {
			const uint8_t r = m->ptr;
			/* writable configuration registers only; sample registers are the harness's */
			if (r < 0x3B || r > 0x60)
				m->reg[r] = v.u.twi.data;
			if (r == 0x6B && (v.u.twi.data & 0x80))
				m->reg[0x6B] = 0x40;  /* DEVICE_RESET */
			m->ptr = (uint8_t)((m->ptr + 1) & 0x7F);
			m->writes++;
		}
		m->index++;
	}
	if (v.u.twi.msg & TWI_COND_READ) {
		const uint8_t d = m->reg[m->ptr];
		m->ptr = (uint8_t)((m->ptr + 1) & 0x7F);
		m->reads++;
		avr_raise_irq(m->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, m->selected, d));
	}
}

int mpu6050_attach(mpu6050 *m, avr_t *avr)
{
	memset(m, 0, sizeof *m);
	m->avr = avr;
	m->reg[0x75] = MPU_ADDR;
	m->reg[0x6B] = 0x40;
	static const char *names[2] = {"8>mpu.out", "32<mpu.in"};
	m->irq = avr_alloc_irq(&avr->irq_pool, 0, 2, names);
	avr_irq_t *in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	avr_irq_t *out = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
	if (!in || !out) {
		in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ('0'), TWI_IRQ_INPUT);
		out = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ('0'), TWI_IRQ_OUTPUT);
	}
	if (!in || !out)
		return -1;
	avr_connect_irq(m->irq + TWI_IRQ_INPUT, in);
	avr_connect_irq(out, m->irq + TWI_IRQ_OUTPUT);
	avr_irq_register_notify(m->irq + TWI_IRQ_OUTPUT, twi_hook, m);
	const int16_t a[3] = {0, 0, 16384}, g[3] = {0, 0, 0};
	mpu6050_set_sample(m, a, g, 0);
	return 0;
}

static void put16(uint8_t *p, int16_t v)
{
	p[0] = (uint8_t)((uint16_t)v >> 8);
	p[1] = (uint8_t)((uint16_t)v & 0xFF);
}

void mpu6050_set_sample(mpu6050 *m, const int16_t accel[3], const int16_t gyro[3], int16_t temp)
{
	for (int i = 0; i < 3; i++) {
		put16(&m->reg[0x3B + 2 * i], accel[i]);
		put16(&m->reg[0x43 + 2 * i], gyro[i]);
	}
	put16(&m->reg[0x41], temp);
}
