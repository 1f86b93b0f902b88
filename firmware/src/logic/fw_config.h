// fw_config.h: compile-time settings shared by the firmware and its host build.
//
// Each can be overridden with -D (the Makefile passes ROBOT_ID, RF_CHANNEL, ...).  The radio
// defaults here must match the host's CONFIG: a robot has no serial link, so its channel, data
// rate and address are fixed at build time (the robot id may also come from EEPROM byte 0).
#ifndef DAFTC_FW_CONFIG_H
#define DAFTC_FW_CONFIG_H

#include <stdint.h>

// USB-serial: 1 Mbaud is exact on a 16 MHz AVR (U2X, UBRR = 1); see firmware/README.md.
#ifndef DAFTC_SERIAL_BAUD
#define DAFTC_SERIAL_BAUD 1000000UL
#endif

// Gateway: how many robots one gateway schedules (its slot table is sized by this).
#ifndef DAFTC_MAX_ROBOTS
#define DAFTC_MAX_ROBOTS 12
#endif

// Radio defaults (CONFIG overrides them on the gateway; the robot keeps them).
#ifndef DAFTC_RF_CHANNEL
#define DAFTC_RF_CHANNEL 76
#endif
#ifndef DAFTC_RF_DATA_RATE
#define DAFTC_RF_DATA_RATE 1  // DATA_RATE_RATE_2MBPS
#endif
#ifndef DAFTC_TICK_US
#define DAFTC_TICK_US 10000u
#endif
#ifndef DAFTC_RF_RETRIES
#define DAFTC_RF_RETRIES 2
#endif
#ifndef DAFTC_RF_RETRY_DELAY
#define DAFTC_RF_RETRY_DELAY 1  // (1 + 1) * 250 us = 500 us: enough for a 24-byte ACK payload
#endif
// Robot i's address is ADDRESS_BASE0..3 followed by i (the byte order written to the radio).
#ifndef DAFTC_ADDRESS_BASE0
#define DAFTC_ADDRESS_BASE0 0x64  // 'd'
#define DAFTC_ADDRESS_BASE1 0x61  // 'a'
#define DAFTC_ADDRESS_BASE2 0x66  // 'f'
#define DAFTC_ADDRESS_BASE3 0x74  // 't'
#endif

// Robot: id used when EEPROM byte 0 holds no valid id (0..31).
#ifndef DAFTC_ROBOT_ID
#define DAFTC_ROBOT_ID 0
#endif
// Robot: motors off when no valid (newer-seq) COMMAND arrived for this long.
#ifndef DAFTC_FAILSAFE_MS
#define DAFTC_FAILSAFE_MS 100u
#endif
// Robot: IMU sampling period.
#ifndef DAFTC_IMU_PERIOD_MS
#define DAFTC_IMU_PERIOD_MS 10u
#endif

// Build identifier for READY (the Makefile passes the first 4 bytes of the git hash).
#ifndef DAFTC_BUILD_ID
#define DAFTC_BUILD_ID 0UL
#endif

#endif  // DAFTC_FW_CONFIG_H
