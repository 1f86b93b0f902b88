/* mpu6050.h: an MPU-6050 on the TWI bus (address 0x68): register file, auto-increment reads,
 * WHO_AM_I = 0x68, PWR_MGMT_1 reset 0x40 (sleep).  The harness sets the sample (raw LSB values,
 * big-endian in 0x3B..0x48: accel x y z, temperature, gyro x y z). */
#ifndef FIL_MPU6050_H
#define FIL_MPU6050_H

#include <stdint.h>

#include "sim_avr.h"

typedef struct mpu6050 {
	avr_irq_t *irq;      /* [0] to the AVR (TWI input), [1] from the AVR (TWI output) */
	avr_t *avr;
	uint8_t reg[128];
	uint8_t selected;    /* address byte of the current transfer (0 = not us) */
	uint8_t ptr;         /* register pointer */
	uint16_t index;      /* bytes written in this transfer */
	uint32_t reads, writes;
} mpu6050;

/* 0 on success, -1 when the MCU has no TWI */
int mpu6050_attach(mpu6050 *m, avr_t *avr);
/* raw sample: accel[3], gyro[3] in sensor LSB, temperature raw */
void mpu6050_set_sample(mpu6050 *m, const int16_t accel[3], const int16_t gyro[3], int16_t temp);

#endif
