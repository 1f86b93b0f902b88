// pins.h: the one pin map of both boards (ATmega328P, Arduino Uno/Nano pin numbers).
//
// Everything that touches a pin takes its number from here; firmware/README.md has the same
// tables for wiring.  Port/bit names are given too, because boot.cpp drives the motor pins
// with direct register writes before the Arduino core runs.
#ifndef DAFTC_FW_PINS_H
#define DAFTC_FW_PINS_H

// ---- both boards: nRF24L01 on the hardware SPI ---------------------------------------------
// SCK = D13 (PB5), MISO = D12 (PB4), MOSI = D11 (PB3) are fixed by the SPI peripheral.
#define PIN_RADIO_CE 9    // PB1
#define PIN_RADIO_CSN 10  // PB2 (also the SPI SS pin, so it must stay an output)
// The radio's IRQ line is not used: the firmware polls the STATUS register.

// ---- robot: TB6612FNG dual H-bridge --------------------------------------------------------
// PWM on Timer0 (fast PWM, ~977 Hz), the only PWM that simavr emulates:
#define PIN_MOTOR_LEFT_PWM 6    // PD6 = OC0A -> PWMA
#define PIN_MOTOR_RIGHT_PWM 5   // PD5 = OC0B -> PWMB
#define PIN_MOTOR_LEFT_IN1 14   // A0 = PC0 -> AIN1
#define PIN_MOTOR_LEFT_IN2 15   // A1 = PC1 -> AIN2
#define PIN_MOTOR_RIGHT_IN1 16  // A2 = PC2 -> BIN1
#define PIN_MOTOR_RIGHT_IN2 17  // A3 = PC3 -> BIN2
#define PIN_MOTOR_STBY 8        // PB0 -> STBY (low = both channels off)
// Port masks for boot.cpp (motors off before the C runtime starts).
#define MOTOR_PORTD_MASK ((1u << 6) | (1u << 5))                            // PWM pins
#define MOTOR_PORTC_MASK ((1u << 0) | (1u << 1) | (1u << 2) | (1u << 3))  // IN pins
#define MOTOR_PORTB_MASK (1u << 0)                                          // STBY

// ---- robot: wheel encoders (quadrature, channel A on an external interrupt) -----------------
#define PIN_ENC_LEFT_A 2   // PD2 = INT0
#define PIN_ENC_LEFT_B 4   // PD4
#define PIN_ENC_RIGHT_A 3  // PD3 = INT1
#define PIN_ENC_RIGHT_B 7  // PD7

// ---- robot: MPU-6050 on the hardware I2C -----------------------------------------------------
// SDA = A4 (PC4), SCL = A5 (PC5); AD0 low -> address 0x68.
#define MPU6050_ADDRESS 0x68

// ---- robot: battery divider -------------------------------------------------------------------
// A7 (ADC7, Nano/Pro Mini only; an Uno's DIP chip has no ADC7 and reports noise) through a
// 20k/10k divider: V_batt = 3 * V_pin.
#define PIN_BATTERY 21  // A7
#define BATTERY_DIVIDER 3

// ---- gateway ------------------------------------------------------------------------------------
// USB-serial on D0/D1 (the board's USB adapter), radio as above; nothing else.
#define PIN_GATEWAY_LED 13  // unused (D13 is SCK); kept here so nobody wires an LED to it

#endif  // DAFTC_FW_PINS_H
