// fw_config.h: compile-time settings shared by the firmware and its host build.
//
// Each can be overridden with -D (the Makefile passes ROBOT_ID, and RF_CHANNEL, ... when given).
// The shared defaults come from protocol/definition.yaml (`defaults:`, generated into
// daftc_protocol.h as DAFTC_DEFAULT_*), the same values the host's CONFIG and the emulator use:
// a robot has no serial link, so its channel, data rate and address are fixed at build time (the
// robot id may also come from EEPROM byte 0).
#ifndef DAFTC_FW_CONFIG_H
#define DAFTC_FW_CONFIG_H

#include <stdint.h>

#include "daftc_protocol.h"

// USB-serial: 1 Mbaud is exact on a 16 MHz AVR (U2X, UBRR = 1); see firmware/README.md.
#ifndef DAFTC_SERIAL_BAUD
#define DAFTC_SERIAL_BAUD 1000000UL
#endif

// Gateway: how many robots one gateway schedules (its slot table is sized by this).
#ifndef DAFTC_MAX_ROBOTS
#define DAFTC_MAX_ROBOTS DAFTC_DEFAULT_MAX_ROBOTS
#endif

// Radio defaults (CONFIG overrides them on the gateway; the robot keeps them).
#ifndef DAFTC_RF_CHANNEL
#define DAFTC_RF_CHANNEL DAFTC_DEFAULT_RF_CHANNEL
#endif
#ifndef DAFTC_RF_DATA_RATE
#define DAFTC_RF_DATA_RATE DAFTC_DEFAULT_RF_DATA_RATE
#endif
#ifndef DAFTC_TICK_US
#define DAFTC_TICK_US DAFTC_DEFAULT_TICK_US
#endif
#ifndef DAFTC_RF_RETRIES
#define DAFTC_RF_RETRIES DAFTC_DEFAULT_RF_RETRIES
#endif
#ifndef DAFTC_RF_RETRY_DELAY
#define DAFTC_RF_RETRY_DELAY DAFTC_DEFAULT_RF_RETRY_DELAY
#endif
// Robot i's address is ADDRESS_BASE0..3 followed by i (the byte order written to the radio).
#ifndef DAFTC_ADDRESS_BASE0
#define DAFTC_ADDRESS_BASE0 DAFTC_DEFAULT_ADDRESS_BASE0
#define DAFTC_ADDRESS_BASE1 DAFTC_DEFAULT_ADDRESS_BASE1
#define DAFTC_ADDRESS_BASE2 DAFTC_DEFAULT_ADDRESS_BASE2
#define DAFTC_ADDRESS_BASE3 DAFTC_DEFAULT_ADDRESS_BASE3
#endif

// Robot: id used when EEPROM byte 0 holds no valid id (0..31).
#ifndef DAFTC_ROBOT_ID
#define DAFTC_ROBOT_ID 0
#endif
// Robot: motors off when no valid (newer-seq) COMMAND arrived for this long.
#ifndef DAFTC_FAILSAFE_MS
#define DAFTC_FAILSAFE_MS DAFTC_DEFAULT_FAILSAFE_MS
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
