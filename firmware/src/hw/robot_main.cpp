// robot_main.cpp: the robot's Arduino entry points and its thin hardware layer: TB6612FNG motors
// on Timer0 PWM, quadrature encoders on INT0/INT1, MPU-6050 over Wire, battery on ADC7, RF24 as a
// receiver with ACK payloads.  All the logic is in src/logic/robot.cpp and safety.cpp.
#include <Arduino.h>
#include <RF24.h>
#include <Wire.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>

#include "auth_eeprom.h"
#include "auth_seam.h"
#include "boot.h"
#include "fw_config.h"
#include "pins.h"
#include "robot.h"
#include "robot_io.h"

using daftc::fw::MotorDrive;
using daftc::fw::Robot;
using daftc::fw::Sensors;

namespace {

RF24 g_radio(PIN_RADIO_CE, PIN_RADIO_CSN);
Robot g_robot;
Sensors g_sensors;
// Radio schedule v2 (src/logic/radio_v2.h) through the authentication seam (auth_seam.h): a
// robot with a valid key in its EEPROM (auth_eeprom.h) runs AUTHENTICATED (AES-128-CMAC units,
// v1 COMMAND/ESTOP refused); one without a key runs the legacy, NOT SECURE null seam.
daftc::fw::RobotAuth g_auth;
bool g_slot_pending;       // an UPLINK is due in this tick's slot
bool g_slot_refused;       // ... for a unit that failed authentication (at most 10 Hz)
uint32_t g_slot_due_us;    // micros() to start sending it (slot start - the RF24 lead)
bool g_imu_pending;        // the IMU sample for that UPLINK
bool g_imu_fired;          // ... was read (and the UPLINK sealed) before this slot
uint32_t g_imu_due_us;
// The next UPLINK, sealed ahead of its slot: sealing (2 CMAC blocks, ~0.93 ms with AES-128)
// must not sit between the slot's start and the packet, or it misses its slot.
uint8_t g_uplink[daftc::RADIO_MAX_PAYLOAD];
uint8_t g_uplink_len;      // 0: none prepared
uint32_t g_uplink_ms;      // millis() when it was prepared (one older than a tick is redone)
uint32_t g_last_group_ms;  // v2 traffic seen recently: the IMU is read before each slot
// From the call to the UPLINK's first bit on air with RF24: stopListening (85 us txDelay + ~7
// register operations of ~19 us), the payload write, 130 us TX settling.
constexpr uint32_t UPLINK_LEAD_US = 390u;
// The UPLINK's first bit goes on air this long after the slot's start as the robot computes it
// (radio_v2.h slot_start_us): the gateway turns its radio to RX only once its window has begun
// and then needs its SPI commands + 130 us RX settling, so a packet that starts at the nominal
// slot start is not heard.  Before the direct receive path below, the robot's own slowness did
// this (it timed its slot from a GROUP it read 0.2-0.4 ms late); with the GROUP read ~50 us
// after its end, a lone robot's UPLINKs landed before the gateway listened: none was relayed
// (measured in simavr, 1 robot: 0 of 46).  Slots are 370 us and an UPLINK's air time 165 us,
// so a common delay keeps them apart; the gateway's window has 800 us of guard at its end.
constexpr uint32_t UPLINK_SLOT_GUARD_US = 400u;
// The IMU read (I2C, 14 bytes at 400 kHz, ~450 us) and the UPLINK's seal (~930 us) end before
// the slot.
constexpr uint32_t IMU_LEAD_US = 2100u;
volatile int16_t g_enc_left;
volatile int16_t g_enc_right;
bool g_radio_up;
bool g_imu_up;
uint32_t g_last_imu_ms;
uint32_t g_last_radio_try_ms;

// ---- encoders: every edge of channel A; PD2/PD4 left, PD3/PD7 right --------------------------
}  // namespace

ISR(INT0_vect) {
    const uint8_t d = PIND;
    g_enc_left = static_cast<int16_t>(
        g_enc_left + daftc::fw::quadrature_step((d & _BV(PD2)) != 0u, (d & _BV(PD4)) != 0u, false));
}

ISR(INT1_vect) {
    const uint8_t d = PIND;
    g_enc_right = static_cast<int16_t>(
        g_enc_right + daftc::fw::quadrature_step((d & _BV(PD3)) != 0u, (d & _BV(PD7)) != 0u, true));
}

namespace {

void encoders_begin() {
    pinMode(PIN_ENC_LEFT_A, INPUT_PULLUP);
    pinMode(PIN_ENC_LEFT_B, INPUT_PULLUP);
    pinMode(PIN_ENC_RIGHT_A, INPUT_PULLUP);
    pinMode(PIN_ENC_RIGHT_B, INPUT_PULLUP);
    EICRA = _BV(ISC00) | _BV(ISC10);  // any logical change
    EIFR = _BV(INTF0) | _BV(INTF1);
    EIMSK = _BV(INT0) | _BV(INT1);
}

void encoders_read(int16_t* left, int16_t* right) {
    const uint8_t sreg = SREG;
    cli();
    *left = g_enc_left;
    *right = g_enc_right;
    SREG = sreg;
}

// ---- motors -----------------------------------------------------------------------------------
// Direct register writes, what analogWrite/digitalWrite do for these pins (Timer0 fast PWM on
// OC0A = PD6 left, OC0B = PD5 right: 0 and 255 are plain digital levels with the PWM output off,
// else OCR0x with COM0x1 set; IN1/IN2 on PC0..PC3, STBY on PB0; pins.h) without their
// pin-number lookups: ~40 cycles instead of ~600 for both channels, which is most of what the
// idle loop did between two radio polls, and the last step of the command-to-PWM path.
void pwm_write(uint8_t com_bit, uint8_t port_bit, volatile uint8_t* ocr, uint8_t v) {
    if (v == 0u || v == 255u) {
        TCCR0A = static_cast<uint8_t>(TCCR0A & ~_BV(com_bit));
        if (v != 0u) {
            PORTD = static_cast<uint8_t>(PORTD | _BV(port_bit));
        } else {
            PORTD = static_cast<uint8_t>(PORTD & ~_BV(port_bit));
        }
    } else {
        *ocr = v;
        TCCR0A = static_cast<uint8_t>(TCCR0A | _BV(com_bit));
    }
}

__attribute__((noinline)) void motors_apply(bool enabled, int16_t left, int16_t right) {
    static_assert(PIN_MOTOR_LEFT_PWM == 6 && PIN_MOTOR_RIGHT_PWM == 5 && PIN_MOTOR_LEFT_IN1 == 14 &&
                      PIN_MOTOR_LEFT_IN2 == 15 && PIN_MOTOR_RIGHT_IN1 == 16 &&
                      PIN_MOTOR_RIGHT_IN2 == 17 && PIN_MOTOR_STBY == 8,
                  "motors_apply writes PD6/PD5 (OC0A/OC0B), PC0..PC3 and PB0 directly");
    if (!enabled) {
        left = 0;
        right = 0;
    }
    const MotorDrive l = daftc::fw::motor_drive(left);
    const MotorDrive r = daftc::fw::motor_drive(right);
    const uint8_t in = static_cast<uint8_t>((l.in1 ? _BV(PC0) : 0u) | (l.in2 ? _BV(PC1) : 0u) |
                                            (r.in1 ? _BV(PC2) : 0u) | (r.in2 ? _BV(PC3) : 0u));
    const uint8_t sreg = SREG;
    cli();  // PORTC/PORTD/TCCR0A read-modify-write: nothing else may write them between
    PORTC = static_cast<uint8_t>((PORTC & ~MOTOR_PORTC_MASK) | in);
    pwm_write(COM0A1, PD6, &OCR0A, l.pwm);
    pwm_write(COM0B1, PD5, &OCR0B, r.pwm);
    if (enabled) {
        PORTB = static_cast<uint8_t>(PORTB | MOTOR_PORTB_MASK);
    } else {
        PORTB = static_cast<uint8_t>(PORTB & ~MOTOR_PORTB_MASK);
    }
    SREG = sreg;
}

// ---- MPU-6050 -----------------------------------------------------------------------------------
bool imu_write(uint8_t reg, uint8_t value) {
    Wire.beginTransmission(MPU6050_ADDRESS);
    if (Wire.write(reg) != 1u || Wire.write(value) != 1u) return false;
    return Wire.endTransmission() == 0u;
}

bool imu_begin() {
    Wire.begin();
    Wire.setClock(400000UL);
    return imu_write(0x6B, 0x00)      // PWR_MGMT_1: wake, internal clock
           && imu_write(0x1A, 0x03)   // CONFIG: DLPF 44 Hz
           && imu_write(0x1B, 0x00)   // GYRO_CONFIG: +-250 deg/s
           && imu_write(0x1C, 0x00);  // ACCEL_CONFIG: +-2 g
}

bool imu_read(Sensors* s) {
    Wire.beginTransmission(MPU6050_ADDRESS);
    if (Wire.write(static_cast<uint8_t>(0x3B)) != 1u) return false;  // ACCEL_XOUT_H
    if (Wire.endTransmission(false) != 0u) return false;
    const uint8_t want = 14u;
    if (Wire.requestFrom(static_cast<uint8_t>(MPU6050_ADDRESS), want) != want) return false;
    uint8_t b[14];
    for (uint8_t i = 0; i < want; ++i) {
        const int v = Wire.read();
        if (v < 0) return false;
        b[i] = static_cast<uint8_t>(v);
    }
    for (uint8_t i = 0; i < 3u; ++i) {
        s->accel[i] = static_cast<int16_t>((static_cast<uint16_t>(b[2 * i]) << 8) | b[2 * i + 1]);
        s->gyro[i] =
            static_cast<int16_t>((static_cast<uint16_t>(b[8 + 2 * i]) << 8) | b[9 + 2 * i]);
    }
    return true;
}

// ---- radio ------------------------------------------------------------------------------------
rf24_datarate_e rf24_rate(uint8_t data_rate) {
    switch (data_rate) {
        case daftc::DATA_RATE_RATE_1MBPS: return RF24_1MBPS;
        case daftc::DATA_RATE_RATE_250KBPS: return RF24_250KBPS;
        default: return RF24_2MBPS;
    }
}

void preload_ack() {
    uint8_t ack[daftc::RADIO_MAX_PAYLOAD];
    const uint8_t len = g_robot.build_ack(g_sensors, ack, sizeof ack);
    if (len == 0u) return;
    g_radio.flush_tx();  // keep exactly one, fresh, ACK payload queued
    if (!g_radio.writeAckPayload(1, ack, len)) g_radio.flush_tx();
}

bool radio_begin() {
    if (!g_radio.begin() || !g_radio.isChipConnected()) return false;
    // RF24 waits csDelay (5 us) after every CSN edge, 10 us per SPI command, only to slow down
    // polling; the nRF24L01+ needs none (CSN high >= 50 ns, CSN to SCK 2 ns: the AVR's
    // instruction time covers both, as in the gateway's nrf24_lean.h).  A GROUP packet's poll +
    // width + payload + STATUS clear is 5 commands: 50 us less on the command-to-PWM path.
    g_radio.csDelay = 0u;
    const uint8_t address[5] = {DAFTC_ADDRESS_BASE0, DAFTC_ADDRESS_BASE1, DAFTC_ADDRESS_BASE2,
                                DAFTC_ADDRESS_BASE3, g_robot.robot_id()};
    g_radio.setAddressWidth(5);
    g_radio.setChannel(DAFTC_RF_CHANNEL);
    if (!g_radio.setDataRate(rf24_rate(DAFTC_RF_DATA_RATE))) return false;
    g_radio.setCRCLength(RF24_CRC_16);
    g_radio.setAutoAck(true);
    g_radio.enableDynamicPayloads();
    g_radio.enableAckPayload();
    g_radio.enableDynamicAck();  // v2: the UPLINK goes without ACK
    g_radio.openReadingPipe(1, address);
    // v2: the gateway's GROUP broadcasts (no ACK) on pipe 0 at address_base + 0xFF
    const uint8_t broadcast[5] = {DAFTC_ADDRESS_BASE0, DAFTC_ADDRESS_BASE1, DAFTC_ADDRESS_BASE2,
                                  DAFTC_ADDRESS_BASE3, daftc::fw::v2::BROADCAST_ADDRESS_BYTE};
    g_radio.openReadingPipe(0, broadcast);
    g_radio.startListening();
    preload_ack();  // READY
    return true;
}

// ---- the receive fast path ---------------------------------------------------------------------
// RF24 configures the radio and sends; the poll and the payload read (every loop pass, and the
// command-to-PWM path) talk to the nRF24L01+ directly, as the gateway's nrf24_lean.h does: CSN on
// PB2 by port writes, one CSN window per command, the STATUS byte that comes free with every
// command's first byte.  RF24 leaves the SPI configured (mode 0, F_CPU/2: its beginTransaction
// sets the same SPCR/SPSR every time) and nothing else on this board uses the SPI or CSN, so the
// two never interleave.  Per GROUP packet: ~45 us instead of RF24's ~140 us (available = 2
// commands, width, payload, STATUS clear: each a beginTransaction, two digitalWrite and, before
// csDelay = 0, 10 us of CSN delays); an empty poll ~2 us instead of ~20.
constexpr uint8_t NRF_R_RX_PL_WID = 0x60u;
constexpr uint8_t NRF_R_RX_PAYLOAD = 0x61u;
constexpr uint8_t NRF_W_STATUS = 0x27u;  // W_REGISTER | STATUS
constexpr uint8_t NRF_FLUSH_RX = 0xE2u;
constexpr uint8_t NRF_NOP = 0xFFu;
constexpr uint8_t NRF_RX_DR = 0x40u;

__attribute__((always_inline)) inline uint8_t spi_xfer(uint8_t b) {
    SPDR = b;
    while ((SPSR & _BV(SPIF)) == 0u) {
    }
    return SPDR;
}
inline void csn_low() {
    static_assert(PIN_RADIO_CSN == 10, "the fast path drives CSN as PB2");
    PORTB = static_cast<uint8_t>(PORTB & ~_BV(PB2));
}
inline void csn_high() { PORTB = static_cast<uint8_t>(PORTB | _BV(PB2)); }

// The STATUS register (one NOP byte).
uint8_t nrf_status() {
    csn_low();
    const uint8_t st = spi_xfer(NRF_NOP);
    csn_high();
    return st;
}

// The RX FIFO's head payload into body (32 bytes): its length, or 0 (a width of 0 or over 32 is
// corrupt: the RX FIFO is flushed, as RF24's getDynamicPayloadSize does).  RX_DR is cleared.
uint8_t nrf_read_payload(uint8_t* body) {
    csn_low();
    (void)spi_xfer(NRF_R_RX_PL_WID);
    const uint8_t n = spi_xfer(NRF_NOP);
    csn_high();
    if (n == 0u || n > daftc::RADIO_MAX_PAYLOAD) {
        csn_low();
        (void)spi_xfer(NRF_FLUSH_RX);
        csn_high();
        return 0u;
    }
    csn_low();
    (void)spi_xfer(NRF_R_RX_PAYLOAD);
    // the next byte's transfer starts as soon as this one is read (16 cycles a byte at F_CPU/2)
    SPDR = NRF_NOP;
    for (uint8_t i = 0; i < n; ++i) {
        while ((SPSR & _BV(SPIF)) == 0u) {
        }
        const uint8_t b = SPDR;
        if (static_cast<uint8_t>(i + 1u) < n) SPDR = NRF_NOP;
        body[i] = b;
    }
    csn_high();
    csn_low();
    (void)spi_xfer(NRF_W_STATUS);
    (void)spi_xfer(NRF_RX_DR);
    csn_high();
    return n;
}

void radio_poll(uint32_t now_ms) {
    // at most the RX FIFO's depth per pass: a radio that fails and reads all zeroes cannot
    // keep the loop here (STATUS 0x00 reads as pipe 0, but then its width 0 flushes the FIFO)
    for (uint8_t k = 0; k < 3u; ++k) {
        const uint8_t pipe = static_cast<uint8_t>((nrf_status() >> 1) & 0x07u);
        if (pipe > 5u) break;  // 0b111: RX FIFO empty (0b110 unused)
        uint8_t body[daftc::RADIO_MAX_PAYLOAD];
        const uint8_t n = nrf_read_payload(body);
        if (n == 0u) continue;
        if (pipe == 0u) {  // v2 GROUP (broadcast): our unit, if any, and our slot
            const uint32_t seen_us = micros();
            // now_ms (read before this poll), not millis(): loop() runs update(now) with it next,
            // and a newer apply time than that read as 2^32 ms elapsed (failsafe + expired)
            const daftc::fw::GroupResult g = g_robot.on_group(body, n, now_ms, seen_us, g_auth);
            if (g.mine) {
                g_last_group_ms = now_ms;
                if (g.has_slot) {
                    g_slot_pending = true;
                    g_slot_refused = g.refused;
                    g_slot_due_us = g.slot_us + UPLINK_SLOT_GUARD_US - UPLINK_LEAD_US;
                    // the IMU read must end before the uplink: if there is no time for it,
                    // it follows the uplink (the sample is then one tick older)
                    g_imu_due_us = g.slot_us - IMU_LEAD_US;
                    g_imu_pending = static_cast<int32_t>(g_imu_due_us - seen_us) >= 0;
                    g_imu_fired = false;
                }
            }
            if (g.kind == daftc::fw::RX_COMMAND_APPLIED || g.kind == daftc::fw::RX_ESTOP) {
                // the PWM follows the unit at once (the command-to-PWM path: not after the
                // rest of this poll and loop() pass)
                const daftc::fw::Safety& sf = g_robot.safety();
                motors_apply(sf.motors_enabled(), sf.duty_left(), sf.duty_right());
            }
            continue;
        }
        if (g_auth.v1_allowed(body, n)) {
            g_robot.on_radio(body, n, now_ms);
        } else {
            g_robot.count_v1_refused();  // reported in the UPLINK's auth_failures
        }
        encoders_read(&g_sensors.encoder_left, &g_sensors.encoder_right);
        preload_ack();
    }
}

// v2: seals the next UPLINK from the current sample (the robot's up counter advances).
void prepare_uplink() {
    encoders_read(&g_sensors.encoder_left, &g_sensors.encoder_right);
    g_uplink_len = g_robot.build_uplink(g_sensors, g_auth, g_uplink, sizeof g_uplink);
    g_uplink_ms = millis();
}

// v2: this tick's UPLINK, without ACK, to the gateway's address (address_base + 0xFE).
void send_uplink() {
    g_slot_pending = false;
    // nothing prepared (or from a tick long gone): sealed now, possibly late
    // a refused unit's slot (robot.h, REFUSED_UPLINK_QUIET_MS: 100 ms apart) takes the one
    // prepared after the previous slot: sealing now would miss the slot, and what it is for is
    // the robot's key, counter and auth_failures, not a fresh sample (it names its sample time)
    const uint32_t max_age_ms = g_slot_refused ? 250u : 15u;
    if (g_uplink_len == 0u || millis() - g_uplink_ms > max_age_ms) prepare_uplink();
    const uint8_t n = g_uplink_len;
    const uint8_t* up = g_uplink;
    g_uplink_len = 0u;
    if (n == 0u) return;
    const uint8_t gateway[5] = {DAFTC_ADDRESS_BASE0, DAFTC_ADDRESS_BASE1, DAFTC_ADDRESS_BASE2,
                                DAFTC_ADDRESS_BASE3, daftc::fw::v2::GATEWAY_ADDRESS_BYTE};
    g_radio.stopListening(gateway);
    g_radio.write(up, n, true);  // multicast = no ACK; returns at TX_DS
    g_radio.startListening();    // restores pipe 0 (broadcast)
    preload_ack();               // stopListening flushed the v1 ACK payload
}

void read_imu_and_battery(uint32_t now) {
    g_sensors.imu_ok = g_imu_up && imu_read(&g_sensors);
    if (g_sensors.imu_ok) g_sensors.sample_ms = now;
    g_sensors.battery = daftc::fw::battery_code(static_cast<uint16_t>(analogRead(PIN_BATTERY)),
                                                BATTERY_DIVIDER);
    encoders_read(&g_sensors.encoder_left, &g_sensors.encoder_right);
}

uint8_t robot_id_from_eeprom() {
    const uint8_t id = eeprom_read_byte(reinterpret_cast<const uint8_t*>(0));
    return id <= 31u ? id : static_cast<uint8_t>(DAFTC_ROBOT_ID);
}

}  // namespace

void setup() {
    // boot.cpp has already driven the motor pins low; set them up as the core expects.
    pinMode(PIN_MOTOR_STBY, OUTPUT);
    pinMode(PIN_MOTOR_LEFT_IN1, OUTPUT);
    pinMode(PIN_MOTOR_LEFT_IN2, OUTPUT);
    pinMode(PIN_MOTOR_RIGHT_IN1, OUTPUT);
    pinMode(PIN_MOTOR_RIGHT_IN2, OUTPUT);
    pinMode(PIN_MOTOR_LEFT_PWM, OUTPUT);
    pinMode(PIN_MOTOR_RIGHT_PWM, OUTPUT);
    motors_apply(false, 0, 0);
    encoders_begin();
    g_imu_up = imu_begin();
    uint16_t caps = daftc::CAPABILITIES_MOTORS | daftc::CAPABILITIES_ENCODERS;
    if (g_imu_up) caps |= daftc::CAPABILITIES_IMU;
    caps |= daftc::CAPABILITIES_RADIO;
    const uint8_t id = robot_id_from_eeprom();
    g_robot.init(id, daftc::fw::boot_reset_status(), DAFTC_FAILSAFE_MS, caps);
    // key + counter reservation; the first reservation write starts in loop() (the endpoint
    // opens nothing until it is persisted: UNRESERVED)
    daftc::fw::auth_eeprom_begin(&g_auth.endpoint(), id);
    g_auth.set_keyed(daftc::fw::auth_eeprom_provisioned());
    g_sensors = Sensors();
    g_sensors.imu_ok = g_imu_up;
    const uint32_t now = millis();
    g_sensors.sample_ms = now;
    g_radio_up = radio_begin();
    g_last_radio_try_ms = now;
    g_last_imu_ms = now;
    daftc::fw::watchdog_start();
}

void loop() {
    if (!daftc::fw::stack_canary_ok()) {
        motors_apply(false, 0, 0);
        for (;;) {
        }  // the stack reached static RAM: motors off, let the watchdog reset the board
    }
    daftc::fw::watchdog_kick();
    if (g_auth.keyed()) daftc::fw::auth_eeprom_service(&g_auth.endpoint());  // never waits
    const uint32_t now = millis();
    if (g_radio_up) {
        radio_poll(now);
    } else if (now - g_last_radio_try_ms >= 500u) {
        g_last_radio_try_ms = now;
        g_radio_up = radio_begin();
    }
    g_robot.update(now);
    const daftc::fw::Safety& s = g_robot.safety();
    motors_apply(s.motors_enabled(), s.duty_left(), s.duty_right());
    // v2: the IMU is read right before this tick's slot (fresh telemetry, and nothing long
    // runs while GROUP packets may arrive); without v2 traffic, every DAFTC_IMU_PERIOD_MS.
    const bool v2 = g_last_group_ms != 0u && now - g_last_group_ms < 30u;
    if (g_imu_pending && static_cast<int32_t>(micros() - g_imu_due_us) >= 0) {
        g_imu_pending = false;
        g_imu_fired = true;
        g_last_imu_ms = now;
        read_imu_and_battery(now);
        prepare_uplink();
    }
    if (g_slot_pending && static_cast<int32_t>(micros() - g_slot_due_us) >= 0) {
        send_uplink();
        if (!g_imu_fired) {  // no time for it before the slot: now, for the next tick's slot
            g_imu_pending = false;
            g_last_imu_ms = now;
            read_imu_and_battery(now);
            prepare_uplink();
        }
    }
    if (!v2 && now - g_last_imu_ms >= DAFTC_IMU_PERIOD_MS) {
        g_last_imu_ms = now;
        read_imu_and_battery(now);
    }
}
