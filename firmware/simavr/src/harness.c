/* fil_harness: the daftc gateway and N robots, from their exact .elf files, in one simavr process.
 *
 *   fil_harness --gateway build/gateway.elf --robot build/robot.elf --robots N
 *               [--script FILE] [--log FILE] [--until-ms T] [--pty] [--wall]
 *               [--chunk-us 100] [--seed S] [--loss R:DOWN:UP] [--physics]
 *
 * All MCUs run at 16 MHz in lockstep chunks (gateway first, then robots 0..N-1): cycle numbers
 * are common time.  Robot i is robot.elf with EEPROM byte 0 = i (its robot id).
 *
 * Gateway UART: bytes for the gateway are queued with the cycle they arrive at and enter the
 * USART one per byte time (simavr's frame time at the configured UBRR); a byte that arrives
 * while two received bytes are still unread is what the real chip would lose (DOR), logged as
 * `overrun`.  Sources: the script (deterministic) or a pty (--pty: its path is the first line on
 * stdout; the simulation starts once a client has opened it; with --wall it is paced to the wall
 * clock, which is what a host expects from a serial port).
 *
 * Script lines (`#` comments): `<cycle> <hex bytes>` (bytes for the gateway UART),
 * `<cycle> loss <robot> <down%> <up%>`, `<cycle> spi_hang <robot>|gw` (the MCU's SPI never
 * completes a byte: its loop hangs in SPI.transfer), `<cycle> enc <robot> <left cps> <right cps>`
 * (encoder edge rates), `<cycle> end`.
 *
 * Event log (one line per event, `<cycle> <kind> ...`, byte-identical run after run in script
 * mode): `uart_tx <hex>` (gateway output, one line per chunk), `pwm <robot> <left> <right>`
 * (signed duty -255..255 from OCR0A/OCR0B, COM0x, IN1/IN2 and STBY, on change, sampled at
 * chunk ends), `baud gw <ubrr> <u2x> <baud>`, `overrun gw <unread>`, `reset <mcu> <mcusr>`,
 * `radio <kind> <robot> <attempt>`, `crash <mcu> <state>`, `stack <mcu> unused=<n> static_end=<a>`
 * (at the end: the stack canary's untouched bytes above the static data), `end`.
 *
 * --pty --lockstep: time stops whenever the gateway has answered all the host's input (see
 * lockstep_wait); for `daftc run --clock lockstep`, deterministic whatever the CPU speed.
 * --lockstep-us US: ... but not before US simulated microseconds since the turn's input came (the
 * host's tick period): a radio-schedule-v2 gateway is paced by the host's batches and answers a
 * tick in ~7.5 ms, so without it 24 s of lockstep mission were ~18 s of firmware time.
 *
 * --eeprom INDEX:FILE: robot INDEX (0..N-1) boots with FILE (raw bytes, <= 1024) as its EEPROM, then
 * its id byte (byte 0) as above: a provisioned robot (`daftc keys eeprom`'s image, key + counter
 * reservation; docs/security.md) runs authenticated.
 *
 * --ids 1,2,3,4: the robots' ids (EEPROM byte 0; default 0..N-1); logs and scripts use the ids
 * for `pwm` and `radio`, the robot's index (0..N-1) for `loss`, `spi_hang` and `enc`.
 *
 * --physics [--physics-us 2000]: the coupling to sim_robot (sim_robot/fil.py), a line protocol on
 * stdout/stdin (after the pty line, if any).  Every physics period, before running on, the
 * harness writes `S <cycle> <left0> <right0> ... <leftN-1> <rightN-1>` (the duties the motor
 * pins apply now, -255..255) and waits for one line
 * `R <hex|-> <encL0> <encR0> <ax0> <ay0> <az0> <gx0> <gy0> <gz0> ...`: the hex bytes (POSE
 * frames of the lab's localisation) go to the host between two gateway frames; the encoder
 * counts are where each wheel must be at the next exchange (the edges are spread evenly over
 * the period, one count per edge of channel A); the six IMU values are the MPU-6050's sample.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_eeprom.h"
#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_io.h"
#include "mpu6050.h"
#include "nrf24.h"
#include "timer_hold.h"

#define F_CPU 16000000u
#define MAX_ROBOTS 16
#define QUEUE_SIZE (1u << 16)

typedef struct logbuf {
	char *p;
	size_t len, cap;
} logbuf;

struct mcu;
typedef struct encoder {
	struct mcu *owner;
	int wheel;          /* 0 left, 1 right */
	int32_t count;      /* quadrature position (2x decoding: one count per A edge) */
	double rate;        /* counts per second (signed) */
	uint8_t a, b;
} encoder;

typedef struct mcu {
	avr_t *avr;
	const char *name;
	int robot;          /* -1 for the gateway */
	nrf24 radio;
	mpu6050 imu;
	int pwm_left, pwm_right;
	int cand_left, cand_right;  /* a new reading, emitted once it has held for two samples */
	uint64_t cand_cycle;
	int crashed;
	uint8_t seen_pc0;   /* a reset has been seen (pc == 0 after start) */
	encoder enc[2];     /* left, right */
	logbuf log;         /* events of this MCU's chunk (robot threads) */
	avr_irq_t *enc_pin[4];  /* PD2 A left, PD4 B left, PD3 A right, PD7 B right */
	timer_hold hold[2];     /* Timer1, Timer2 (see timer_hold.h) */
	uint32_t static_end;    /* first RAM byte after .data and .bss (the canary's start) */
} mcu;

typedef struct script_ev {
	uint64_t cycle;
	int kind;           /* 0 bytes, 1 loss, 2 spi_hang, 3 enc, 4 end */
	int robot, a, b;
	double ra, rb;
	uint32_t off, len;  /* bytes in script_bytes */
} script_ev;

static struct {
	mcu gw;
	mcu robots[MAX_ROBOTS];
	int n_robots;
	const char *eeprom[MAX_ROBOTS];  /* --eeprom images, NULL = erased (0xFF) but for the id */
	nrf_ether ether;
	FILE *log;
	int out_fd;         /* our stdout (the library's printf goes to stderr) */
	uint64_t chunk;     /* cycles */
	uint64_t until;     /* cycles, 0 = forever */
	/* gateway UART */
	avr_irq_t *uart_in;
	avr_uart_t *uart;
	uint8_t q[QUEUE_SIZE];
	uint64_t q_cycle[QUEUE_SIZE];
	uint32_t q_head, q_tail;
	uint8_t tx_buf[4096];
	uint32_t tx_len;
	uint64_t tx_cycle;
	uint32_t ubrr_logged;
	uint64_t overruns, rx_bytes, tx_bytes;
	int pacer_armed;
	uint64_t last_push;
	/* script */
	script_ev *ev;
	size_t n_ev, next_ev;
	uint8_t *script_bytes;
	size_t script_len;
	/* pty */
	int pty;
	int wall;
	int physics;
	uint64_t phys_period;   /* cycles between physics exchanges */
	uint8_t extra[8192];    /* bytes from the physics side for the host (POSE), sent between frames */
	uint32_t extra_len;
	int tx_at_boundary;     /* the gateway's last byte to the pty was a frame delimiter */
	int ids[MAX_ROBOTS];
	/* --lockstep */
	int lockstep;
	uint8_t frame_pos, frame_code, frame_id;
	int turn_done;          /* the gateway finished a LINK_STATS/READY/ERROR since the input ran out */
	uint64_t turn_min;      /* --lockstep-us: a turn lasts at least this many cycles (0: no minimum) */
	uint64_t turn_start;    /* the cycle the current turn's input arrived at */
} H;

static int hexval(int c);
static void logf_(uint64_t cycle, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* While robots run in worker threads, each MCU's events go to its own buffer, which the main
 * thread writes out in robot order after the chunk: the log stays byte-identical. */
static __thread logbuf *t_logbuf;

static void logf_(uint64_t cycle, const char *fmt, ...)
{
	if (!H.log)
		return;
	char line[512];
	int n = snprintf(line, sizeof line, "%llu ", (unsigned long long)cycle);
	va_list ap;
	va_start(ap, fmt);
	n += vsnprintf(line + n, sizeof line - (size_t)n - 1, fmt, ap);
	va_end(ap);
	if (n > (int)sizeof line - 2)
		n = (int)sizeof line - 2;
	line[n++] = '\n';
	logbuf *b = t_logbuf;
	if (!b) {
		fwrite(line, 1, (size_t)n, H.log);
		return;
	}
	if (b->len + (size_t)n > b->cap) {
		b->cap = (b->cap + (size_t)n) * 2;
		b->p = realloc(b->p, b->cap);
		if (!b->p)
			abort();
	}
	memcpy(b->p + b->len, line, (size_t)n);
	b->len += (size_t)n;
}

static void die(const char *fmt, ...) __attribute__((format(printf, 1, 2), noreturn));
static void die(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fprintf(stderr, "fil_harness: ");
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
	exit(2);
}

static void quiet_logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
	(void)avr;
	if (level <= LOG_ERROR) {
		fprintf(stderr, "simavr: ");
		vfprintf(stderr, fmt, ap);
	}
}

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
	(void)avr; (void)how_long;
}

/* ---- gateway UART ------------------------------------------------------------------------------ */

/* Lockstep pacing watches the gateway's frames: the message id of a COBS frame is its third
 * encoded byte when the first code byte is >= 3 (no zero in version and id). */
static void track_frame(uint8_t b)
{
	if (b == 0x00) {
		const uint8_t id = H.frame_id;
		if (id == 0x20 || id == 0x02 || id == 0x7F)  /* LINK_STATS, READY, ERROR: a turn ends */
			H.turn_done = 1;
		H.frame_pos = 0;
		H.frame_id = 0;
		return;
	}
	if (H.frame_pos == 0)
		H.frame_code = b;
	else if (H.frame_pos == 2 && H.frame_code >= 3)
		H.frame_id = b;
	if (H.frame_pos < 255)
		H.frame_pos++;
}

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	track_frame((uint8_t)value);
	if (H.tx_len == 0)
		H.tx_cycle = H.gw.avr->cycle;
	if (H.tx_len < sizeof H.tx_buf)
		H.tx_buf[H.tx_len++] = (uint8_t)value;
	H.tx_bytes++;
}

static void arm_pacer(void);

static void queue_byte(uint8_t b, uint64_t cycle)
{
	const uint32_t next = (H.q_tail + 1u) & (QUEUE_SIZE - 1u);
	if (next == H.q_head)
		die("gateway input queue full (%u bytes)", QUEUE_SIZE);
	H.q[H.q_tail] = b;
	H.q_cycle[H.q_tail] = cycle;
	H.q_tail = next;
	arm_pacer();
}

static avr_uart_t *find_uart(avr_t *avr)
{
	for (avr_io_t *p = avr->io_port; p; p = p->next) {
		if (p->kind && strcmp(p->kind, "uart") == 0 && ((avr_uart_t *)p)->name == '0')
			return (avr_uart_t *)p;
	}
	return NULL;
}

static avr_cycle_count_t uart_pacer(avr_t *avr, avr_cycle_count_t when, void *param);

static avr_cycle_count_t byte_period(void)
{
	const avr_cycle_count_t p = H.uart->cycles_per_byte;
	return p ? p : 160;
}

/* Arms the pacer for the queue's head (not before its cycle, one frame time after the last). */
static void arm_pacer(void)
{
	if (H.pacer_armed || H.q_head == H.q_tail)
		return;
	avr_t *avr = H.gw.avr;
	uint64_t at = H.q_cycle[H.q_head];
	if (H.last_push && at < H.last_push + byte_period())
		at = H.last_push + byte_period();
	H.pacer_armed = 1;
	avr_cycle_timer_register(avr, at > avr->cycle ? at - avr->cycle : 1, uart_pacer, NULL);
}

/* One byte per frame time, as on the wire. */
static avr_cycle_count_t uart_pacer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)param;
	if (!(avr->data[0xC1] & 0x10))  /* RXEN0 off: the bytes wait (the host retries anyway) */
		return when + 160;
	if (H.q_head == H.q_tail) {
		H.pacer_armed = 0;
		return 0;
	}
	if (H.q_cycle[H.q_head] > when)
		return H.q_cycle[H.q_head];
	const uint32_t unread = (uint32_t)((H.uart->input.write - H.uart->input.read) & 63u);
	if (unread >= 2) {
		H.overruns++;
		logf_(when, "overrun gw %u", unread);
	}
	avr_raise_irq(H.uart_in, H.q[H.q_head]);
	H.q_head = (H.q_head + 1u) & (QUEUE_SIZE - 1u);
	H.rx_bytes++;
	H.last_push = when;
	H.turn_done = 0;  /* a turn ends with an answer after the last byte */
	if (H.q_head == H.q_tail) {
		H.pacer_armed = 0;
		return 0;
	}
	const uint64_t next = H.q_cycle[H.q_head] > when + byte_period() ? H.q_cycle[H.q_head] : when + byte_period();
	return next;
}

static void log_baud(void)
{
	avr_t *avr = H.gw.avr;
	const uint32_t ubrr = (uint32_t)avr->data[0xC4] | ((uint32_t)(avr->data[0xC5] & 0x0F) << 8);
	const uint32_t u2x = (avr->data[0xC0] >> 1) & 1u;
	const uint32_t key = 0x10000u | (u2x << 12) | ubrr;
	if (!(avr->data[0xC1] & 0x18) || key == H.ubrr_logged)
		return;
	H.ubrr_logged = key;
	const uint32_t baud = F_CPU / ((u2x ? 8u : 16u) * (ubrr + 1u));
	logf_(avr->cycle, "baud gw %u %u %u", ubrr, u2x, baud);
}

static void write_pty(const uint8_t *buf, uint32_t len);

static void flush_tx_log(void)
{
	if (H.tx_len == 0)
		return;
	if (H.log) {
		fprintf(H.log, "%llu uart_tx ", (unsigned long long)H.tx_cycle);
		for (uint32_t i = 0; i < H.tx_len; i++)
			fprintf(H.log, "%02x", H.tx_buf[i]);
		fputc('\n', H.log);
	}
	if (H.pty >= 0)
		write_pty(H.tx_buf, H.tx_len);
	if (H.tx_len)
		H.tx_at_boundary = H.tx_buf[H.tx_len - 1] == 0x00;
	H.tx_len = 0;
}

static void flush_extra(void)
{
	if (H.extra_len == 0 || !H.tx_at_boundary)
		return;
	if (H.pty >= 0)
		write_pty(H.extra, H.extra_len);
	if (H.log) {
		fprintf(H.log, "%llu extra_tx ", (unsigned long long)H.gw.avr->cycle);
		for (uint32_t i = 0; i < H.extra_len; i++)
			fprintf(H.log, "%02x", H.extra[i]);
		fputc('\n', H.log);
	}
	H.extra_len = 0;
}

static void write_pty(const uint8_t *buf, uint32_t len)
{
	{
		uint32_t off = 0;
		while (off < len) {
			const ssize_t n = write(H.pty, buf + off, len - off);
			if (n < 0) {
				if (errno == EAGAIN || errno == EINTR) {
					struct pollfd p = {.fd = H.pty, .events = POLLOUT};
					poll(&p, 1, 10);
					continue;
				}
				break;  /* the client went away: drop */
			}
			off += (uint32_t)n;
		}
	}
}

/* ---- robots: PWM readout, encoders ------------------------------------------------------------- */

static int channel_duty(avr_t *avr, int pwm_bit, int com_bit, uint8_t ocr_addr, int in1, int in2)
{
	const uint8_t tccr0a = avr->data[0x44];
	const uint8_t portd = avr->data[0x2B], portc = avr->data[0x28], portb = avr->data[0x25];
	if (!(portb & 1))
		return 0;  /* STBY low: both channels off */
	int mag;
	if (tccr0a & (1u << com_bit))
		mag = avr->data[ocr_addr];           /* fast PWM, non-inverting: OCR0x */
	else
		mag = (portd & (1u << pwm_bit)) ? 255 : 0;  /* plain digital level */
	const int a = (portc >> in1) & 1, b = (portc >> in2) & 1;
	if (a && !b) return mag;
	if (b && !a) return -mag;
	return 0;
}

static void check_pwm(mcu *m)
{
	const int l = channel_duty(m->avr, 6, 7, 0x47, 0, 1);
	const int r = channel_duty(m->avr, 5, 5, 0x48, 2, 3);
	/* the firmware writes one channel after the other: a reading is taken as the applied duty
	 * once two consecutive chunk-end samples agree, and dated by the first of them */
	if (l == m->pwm_left && r == m->pwm_right) {
		m->cand_left = l;
		m->cand_right = r;
		return;
	}
	if (l == m->cand_left && r == m->cand_right) {
		m->pwm_left = l;
		m->pwm_right = r;
		logf_(m->cand_cycle, "pwm %d %d %d", H.ids[m->robot], l, r);
		return;
	}
	m->cand_left = l;
	m->cand_right = r;
	m->cand_cycle = m->avr->cycle;
}

/* Quadrature for 2x decoding on A: forward = A leads B, so after the A edge a != b. */
static void enc_step(mcu *m, int w, int dir)
{
	encoder *e = &m->enc[w];
	const int invert = (w == 1);  /* the mirrored right wheel counts the other way */
	const int fwd = invert ? -dir : dir;
	e->a ^= 1u;
	e->b = (uint8_t)(fwd > 0 ? !e->a : e->a);
	/* the encoder drives these inputs: tell simavr, or its pull-up emulation restores them to 1
	 * at the firmware's next PORTD write */
	const encoder *l = &m->enc[0], *r = &m->enc[1];
	avr_ioport_external_t ext = {.name = 'D', .mask = 0x9C,
	                             .value = (uint8_t)((l->a << 2) | (r->a << 3) | (l->b << 4) | (r->b << 7))};
	avr_ioctl(m->avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &ext);
	avr_raise_irq(m->enc_pin[2 * w + 1], e->b);
	avr_raise_irq(m->enc_pin[2 * w], e->a);
	e->count += dir;
}

/* One edge per call, every F_CPU / |rate| cycles (at most one per 20 us); idle at rate 0. */
static avr_cycle_count_t enc_edge(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr;
	encoder *e = (encoder *)param;
	if (e->rate == 0.0)
		return 0;
	enc_step(e->owner, e->wheel, e->rate > 0 ? +1 : -1);
	double period = (double)F_CPU / (e->rate > 0 ? e->rate : -e->rate);
	if (period < 320.0)
		period = 320.0;
	return when + (avr_cycle_count_t)period;
}

static void enc_set_rate(mcu *m, int w, double rate)
{
	encoder *e = &m->enc[w];
	const int was_idle = (e->rate == 0.0);
	e->rate = rate;
	if (rate == 0.0) {
		avr_cycle_timer_cancel(m->avr, enc_edge, e);
		return;
	}
	if (was_idle || !avr_cycle_timer_status(m->avr, enc_edge, e)) {
		double period = (double)F_CPU / (rate > 0 ? rate : -rate);
		if (period < 320.0)
			period = 320.0;
		avr_cycle_timer_register(m->avr, (avr_cycle_count_t)period, enc_edge, e);
	}
}

/* The stack canary (boot.cpp paints free RAM with 0xA5 in .init3, from the end of the static
 * data up to the initial stack pointer): `stack <mcu> unused=<n> static_end=<addr>`, n = canary
 * bytes never overwritten from the static data's end up, i.e. the headroom the run left. */
#define STACK_CANARY 0xA5
static void log_stack(mcu *m, uint64_t cycle)
{
	const uint32_t ramend = 0x8FFu;
	uint32_t a = m->static_end, n = 0;
	/* .noinit (the boot's saved reset cause, 2 bytes) follows .bss and is not painted */
	for (int k = 0; k < 16 && a <= ramend && m->avr->data[a] != STACK_CANARY; k++)
		a++;
	while (a + n <= ramend && m->avr->data[a + n] == STACK_CANARY)
		n++;
	logf_(cycle, "stack %s unused=%u static_end=%u", m->name, n, a);
}

/* ---- setup ---------------------------------------------------------------------------------- */

static void on_radio(void *ctx, uint64_t cycle, const char *kind, int tx, int rx, int value)
{
	(void)ctx; (void)tx;
	logf_(cycle, "radio %s %d %d", kind, rx > 0 ? H.ids[rx - 1] : -1, value);
}

/* the robots' battery voltage in the harness, mV: sim_robot's scenario default (firmware.battery_v 6.0) */
#define HARNESS_BATTERY_MV 6000

static void load_mcu(mcu *m, const char *elf, const char *name, int robot)
{
	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	if (elf_read_firmware(elf, &fw) != 0)
		die("cannot read %s", elf);
	m->avr = avr_make_mcu_by_name("atmega328p");
	if (!m->avr)
		die("simavr has no atmega328p");
	avr_init(m->avr);
	m->avr->frequency = F_CPU;
	fw.frequency = F_CPU;
	avr_load_firmware(m->avr, &fw);
	m->static_end = 0x100u + fw.datasize + fw.bsssize;
	m->avr->frequency = F_CPU;
	m->avr->sleep = no_sleep;
	m->avr->log = LOG_ERROR;
	avr_extint_set_strict_lvl_trig(m->avr, 0, 0);
	avr_extint_set_strict_lvl_trig(m->avr, 1, 0);
	m->name = name;
	m->robot = robot;
	nrf24_attach(&m->radio, &H.ether, m->avr);
	if (timer_hold_attach(&m->hold[0], m->avr, '1') != 0 || timer_hold_attach(&m->hold[1], m->avr, '2') != 0)
		die("%s: no Timer1/Timer2", name);
	if (robot >= 0 && H.eeprom[robot]) {
		static uint8_t image[1024];
		FILE *f = fopen(H.eeprom[robot], "rb");
		if (!f)
			die("robot %d: cannot open EEPROM image %s", robot, H.eeprom[robot]);
		const size_t got = fread(image, 1, sizeof image, f);
		const int more = fgetc(f) != EOF;
		fclose(f);
		if (got == 0 || more)
			die("robot %d: EEPROM image %s must hold 1..1024 bytes", robot, H.eeprom[robot]);
		avr_eeprom_desc_t d = {.ee = image, .offset = 0, .size = (uint32_t)got};
		avr_ioctl(m->avr, AVR_IOCTL_EEPROM_SET, &d);
	}
	if (robot >= 0) {
		uint8_t id = (uint8_t)H.ids[robot];
		avr_eeprom_desc_t d = {.ee = &id, .offset = 0, .size = 1};
		avr_ioctl(m->avr, AVR_IOCTL_EEPROM_SET, &d);  /* (its return value is not meaningful) */
		uint8_t back = 0xFF;
		avr_eeprom_desc_t g = {.ee = &back, .offset = 0, .size = 1};
		avr_ioctl(m->avr, AVR_IOCTL_EEPROM_GET, &g);
		if (g.ee && g.ee[0] != id)
			die("cannot set the EEPROM of robot %d", robot);
		if (mpu6050_attach(&m->imu, m->avr) != 0)
			die("robot %d: no TWI", robot);
		/* the battery: HARNESS_BATTERY_MV through the 20k/10k divider on ADC7 (firmware/src/hw/pins.h),
		 * AVCC = AREF = 5 V, as on the board (without it the ADC reads 0 V and the host's pre-arm
		 * battery check refuses the team) */
		m->avr->vcc = m->avr->avcc = m->avr->aref = 5000;
		avr_raise_irq(avr_io_getirq(m->avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC7), HARNESS_BATTERY_MV / 3);
		const int pins[4] = {2, 4, 3, 7};
		for (int i = 0; i < 4; i++)
			m->enc_pin[i] = avr_io_getirq(m->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), pins[i]);
		for (int w = 0; w < 2; w++) {
			m->enc[w].owner = m;
			m->enc[w].wheel = w;
			m->enc[w].a = 1;  /* the inputs idle high (INPUT_PULLUP) */
			m->enc[w].b = 1;
		}
	}
}

static void setup_gateway_uart(void)
{
	avr_t *avr = H.gw.avr;
	uint32_t f = 0;
	avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &f);
	f &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &f);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_hook, NULL);
	H.uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	H.uart = find_uart(avr);
	if (!H.uart || !H.uart_in)
		die("gateway: no USART0");
}

/* ---- script ----------------------------------------------------------------------------------- */

static int hexval(int c)
{
	if (c >= '0' && c <= '9') return c - '0';
	if (c >= 'a' && c <= 'f') return c - 'a' + 10;
	if (c >= 'A' && c <= 'F') return c - 'A' + 10;
	return -1;
}

static void load_script(const char *path)
{
	FILE *f = fopen(path, "r");
	if (!f)
		die("cannot open script %s", path);
	char *line = NULL;
	size_t cap = 0, cap_ev = 0, cap_b = 0;
	ssize_t n;
	int lineno = 0;
	uint64_t last = 0;
	while ((n = getline(&line, &cap, f)) >= 0) {
		lineno++;
		char *p = line;
		while (*p == ' ' || *p == '\t') p++;
		if (*p == '#' || *p == '\n' || *p == 0)
			continue;
		char *end;
		const unsigned long long cyc = strtoull(p, &end, 10);
		if (end == p)
			die("%s:%d: a line starts with its cycle number", path, lineno);
		if (cyc < last)
			die("%s:%d: cycle %llu goes back in time", path, lineno, cyc);
		last = cyc;
		p = end;
		while (*p == ' ' || *p == '\t') p++;
		if (H.n_ev == cap_ev) {
			cap_ev = cap_ev ? 2 * cap_ev : 256;
			H.ev = realloc(H.ev, cap_ev * sizeof *H.ev);
			if (!H.ev) die("out of memory");
		}
		script_ev *e = &H.ev[H.n_ev];
		memset(e, 0, sizeof *e);
		e->cycle = cyc;
		if (strncmp(p, "loss", 4) == 0) {
			e->kind = 1;
			if (sscanf(p + 4, "%d %d %d", &e->robot, &e->a, &e->b) != 3)
				die("%s:%d: loss <robot> <down%%> <up%%>", path, lineno);
		} else if (strncmp(p, "spi_hang", 8) == 0) {
			e->kind = 2;
			const char *q = p + 8;
			while (*q == ' ' || *q == '\t') q++;
			if (strncmp(q, "gw", 2) == 0)
				e->robot = -1;  /* the gateway */
			else if (sscanf(q, "%d", &e->robot) != 1)
				die("%s:%d: spi_hang <robot>|gw", path, lineno);
		} else if (strncmp(p, "enc", 3) == 0) {
			e->kind = 3;
			if (sscanf(p + 3, "%d %lf %lf", &e->robot, &e->ra, &e->rb) != 3)
				die("%s:%d: enc <robot> <left counts/s> <right counts/s>", path, lineno);
		} else if (strncmp(p, "end", 3) == 0) {
			e->kind = 4;
		} else {
			e->kind = 0;
			e->off = (uint32_t)H.script_len;
			for (;;) {
				while (*p == ' ' || *p == '\t') p++;
				if (*p == '\n' || *p == 0 || *p == '#') break;
				const int hi = hexval(p[0]), lo = hexval(p[1]);
				if (hi < 0 || lo < 0)
					die("%s:%d: bad hex byte '%.2s'", path, lineno, p);
				if (H.script_len == cap_b) {
					cap_b = cap_b ? 2 * cap_b : 4096;
					H.script_bytes = realloc(H.script_bytes, cap_b);
					if (!H.script_bytes) die("out of memory");
				}
				H.script_bytes[H.script_len++] = (uint8_t)(hi * 16 + lo);
				p += 2;
			}
			e->len = (uint32_t)(H.script_len - e->off);
		}
		if ((e->kind == 1 || e->kind == 3 || (e->kind == 2 && e->robot != -1)) &&
		    (e->robot < 0 || e->robot >= H.n_robots))
			die("%s:%d: no robot %d", path, lineno, e->robot);
		H.n_ev++;
	}
	free(line);
	fclose(f);
}

/* Script events up to (and including) cycle `upto`. */
static int run_script(uint64_t upto)
{
	while (H.next_ev < H.n_ev && H.ev[H.next_ev].cycle <= upto) {
		const script_ev *e = &H.ev[H.next_ev++];
		switch (e->kind) {
		case 0:
			for (uint32_t i = 0; i < e->len; i++)
				queue_byte(H.script_bytes[e->off + i], e->cycle);
			break;
		case 1:
			H.ether.loss_down[e->robot + 1] = (uint8_t)e->a;
			H.ether.loss_up[e->robot + 1] = (uint8_t)e->b;
			logf_(e->cycle, "loss %d %d %d", e->robot, e->a, e->b);
			break;
		case 2:
			if (e->robot < 0) {
				nrf24_set_spi_hang(&H.gw.radio, 1);
				logf_(e->cycle, "spi_hang gw");
			} else {
				nrf24_set_spi_hang(&H.robots[e->robot].radio, 1);
				logf_(e->cycle, "spi_hang %d", e->robot);
			}
			break;
		case 3:
			enc_set_rate(&H.robots[e->robot], 0, e->ra);
			enc_set_rate(&H.robots[e->robot], 1, e->rb);
			break;
		case 4:
			return 1;
		}
	}
	return 0;
}

/* ---- pty ---------------------------------------------------------------------------------------- */

static int open_pty(char *path, size_t cap)
{
	const int m = posix_openpt(O_RDWR | O_NOCTTY);
	if (m < 0 || grantpt(m) != 0 || unlockpt(m) != 0)
		die("cannot open a pty: %s", strerror(errno));
	const char *name = ptsname(m);
	if (!name)
		die("ptsname: %s", strerror(errno));
	snprintf(path, cap, "%s", name);
	const int s = open(name, O_RDWR | O_NOCTTY);
	if (s < 0)
		die("cannot open %s: %s", name, strerror(errno));
	struct termios t;
	if (tcgetattr(s, &t) == 0) {
		cfmakeraw(&t);
		tcsetattr(s, TCSANOW, &t);
	}
	close(s);  /* from now on POLLHUP on the master until a client opens the slave */
	fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
	return m;
}

static void wait_for_client(void)
{
	for (;;) {
		struct pollfd p = {.fd = H.pty, .events = POLLIN};
		const int r = poll(&p, 1, 20);
		if (r >= 0 && !(p.revents & POLLHUP))
			break;
		struct timespec ts = {0, 20 * 1000 * 1000};
		nanosleep(&ts, NULL);
	}
}

static void pump_pty(uint64_t cycle)
{
	uint8_t buf[4096];
	for (;;) {
		const ssize_t n = read(H.pty, buf, sizeof buf);
		if (n <= 0)
			break;
		for (ssize_t i = 0; i < n; i++)
			queue_byte(buf[i], cycle);
	}
}

/* --lockstep: once the host's bytes have all entered the UART and the gateway has answered
 * with a LINK_STATS (one per tick), READY or ERROR, time stops until the host writes again; the
 * bytes of one turn (read until the host has been quiet for 2 ms) are stamped with the cycle
 * time stopped at.  The simulated time a turn takes depends only on the byte stream, so a
 * lockstep host gets the same run whatever the CPU speed. */
static void lockstep_wait(uint64_t t)
{
	if (H.q_head != H.q_tail || !H.turn_done)
		return;
	if (H.turn_min && t - H.turn_start < H.turn_min)
		return;  /* --lockstep-us: the host's tick period has not elapsed in simulated time yet */
	struct pollfd p = {.fd = H.pty, .events = POLLIN};
	for (;;) {
		const int r = poll(&p, 1, 1000);
		if (r > 0 && (p.revents & POLLIN))
			break;
		if (r > 0 && (p.revents & POLLHUP)) {
			struct timespec ts = {0, 20 * 1000 * 1000};
			nanosleep(&ts, NULL);  /* no client (yet, or any more): wait for one */
		}
	}
	H.turn_start = t;
	for (;;) {
		pump_pty(t);
		const int r = poll(&p, 1, 2);
		if (r <= 0 || !(p.revents & POLLIN))
			break;
	}
	H.turn_done = 0;
}

static double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

/* ---- physics coupling (see physics protocol in the header comment) ---------------------- */

static void physics_exchange(uint64_t t)
{
	char line[65536];
	int n = snprintf(line, sizeof line, "S %llu", (unsigned long long)t);
	for (int i = 0; i < H.n_robots; i++) {
		mcu *m = &H.robots[i];
		const int l = channel_duty(m->avr, 6, 7, 0x47, 0, 1);
		const int r = channel_duty(m->avr, 5, 5, 0x48, 2, 3);
		n += snprintf(line + n, sizeof line - (size_t)n, " %d %d", l, r);
	}
	line[n++] = '\n';
	if (write(H.out_fd, line, (size_t)n) != n)
		die("physics: cannot write to stdout");
	if (!fgets(line, sizeof line, stdin))
		die("physics: stdin closed");
	char *p = line;
	if (p[0] != 'R' || p[1] != ' ')
		die("physics: expected 'R ...', got '%.40s'", line);
	p += 2;
	if (*p == '-') {
		p++;
	} else {
		while (hexval(p[0]) >= 0 && hexval(p[1]) >= 0) {
			if (H.extra_len < sizeof H.extra)
				H.extra[H.extra_len++] = (uint8_t)(hexval(p[0]) * 16 + hexval(p[1]));
			p += 2;
		}
	}
	const double period_s = (double)H.phys_period / F_CPU;
	for (int i = 0; i < H.n_robots; i++) {
		mcu *m = &H.robots[i];
		long v[8];
		for (int k = 0; k < 8; k++) {
			char *end;
			v[k] = strtol(p, &end, 10);
			if (end == p)
				die("physics: robot %d needs 8 numbers (encL encR ax ay az gx gy gz)", i);
			p = end;
		}
		for (int w = 0; w < 2; w++)
			enc_set_rate(m, w, (double)(v[w] - m->enc[w].count) / period_s);
		const int16_t a[3] = {(int16_t)v[2], (int16_t)v[3], (int16_t)v[4]};
		const int16_t g[3] = {(int16_t)v[5], (int16_t)v[6], (int16_t)v[7]};
		mpu6050_set_sample(&m->imu, a, g, 0);
	}
}

/* ---- main loop ------------------------------------------------------------------------------- */

/* The chunk's end as a cycle timer: simavr's core then runs instructions back to back inside one
 * avr_run until the next timer (run_cycle_limit, 1 by default, lets it), and stops on the same
 * instruction boundary as one avr_run per instruction would: a timer registered by an
 * instruction (every SPI byte) re-clamps the run, a pending interrupt ends it.  Nothing happens
 * at this timer; it only bounds the run. */
static avr_cycle_count_t chunk_end(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr; (void)when; (void)param;
	return 0;
}

#define RUN_CYCLE_LIMIT (1u << 30)

static int run_mcu(mcu *m, uint64_t target)
{
	avr_t *avr = m->avr;
	if (m->crashed || avr->cycle >= target)
		return 0;
	avr->run_cycle_limit = RUN_CYCLE_LIMIT;  /* (avr_reset sets it back to 1) */
	avr_cycle_timer_register(avr, target - avr->cycle, chunk_end, NULL);
	while (avr->cycle < target) {
		avr->run(avr);  /* (not cached: simavr's watchdog swaps it for one call to reset the MCU) */
		if (__builtin_expect(avr->pc != 0 && !m->seen_pc0 && avr->state < cpu_Done, 1))
			continue;
		const int st = avr->state;
		if (st == cpu_Done || st == cpu_Crashed) {
			m->crashed = 1;
			logf_(avr->cycle, "crash %s %d", m->name, st);
			return -1;
		}
		if (avr->pc == 0 && avr->cycle > 16) {
			/* a reset (watchdog): log once per reset, restart our models' SPI state */
			if (!m->seen_pc0) {
				m->seen_pc0 = 1;
				logf_(avr->cycle, "reset %s %u", m->name, avr->data[0x54]);
				nrf24_mcu_reset(&m->radio);
				timer_hold_reset(&m->hold[0]);
				timer_hold_reset(&m->hold[1]);
				if (m->robot >= 0) {
					for (int w = 0; w < 2; w++)
						enc_set_rate(m, w, m->enc[w].rate);
				} else {
					H.pacer_armed = 0;
					arm_pacer();
				}
				avr->run_cycle_limit = RUN_CYCLE_LIMIT;
				if (avr->cycle < target && !avr_cycle_timer_status(avr, chunk_end, NULL))
					avr_cycle_timer_register(avr, target - avr->cycle, chunk_end, NULL);
			}
		} else {
			m->seen_pc0 = 0;
		}
	}
	return 0;
}

/* ---- robot worker threads --------------------------------------------------------------------
 * Per chunk the gateway runs alone (it hands radio packets to the robots' timers), then the
 * robots run in parallel: thread k (0 = main) runs robots k, k + T, ...  A robot touches only
 * its own MCU, its radio and, when it is the addressed receiver, the gateway radio's result
 * fields; events go to per-MCU buffers written out in robot order. */
#define MAX_THREADS 8
static struct {
	int n;
	pthread_t th[MAX_THREADS];
	atomic_uint_fast64_t go;
	atomic_int done;
	uint64_t target;
	volatile int quit;
} W;

/* Robots k, k + step, ... up to the target cycle, on the calling thread. */
static void run_robots(int k, int step, uint64_t target)
{
	for (int i = k; i < H.n_robots; i += step) {
		t_logbuf = &H.robots[i].log;
		run_mcu(&H.robots[i], target);
	}
	t_logbuf = NULL;
}

static void *worker(void *arg)
{
	const int k = (int)(intptr_t)arg;
	uint_fast64_t seen = 0;
	for (;;) {
		uint_fast64_t g;
		int spins = 0;
		while ((g = atomic_load_explicit(&W.go, memory_order_acquire)) == seen) {
			if (++spins > 200)
				sched_yield();
		}
		seen = g;
		if (W.quit)
			return NULL;
		run_robots(k, W.n, W.target);
		atomic_fetch_add_explicit(&W.done, 1, memory_order_acq_rel);
	}
}

/* A robot radio that is transmitting (or has a transmission scheduled) may touch another MCU in
 * this chunk: attempt_start() hands its packet to the receivers, registering timers on their
 * simavr cores and drawing from their loss generators.  Two robots doing that to the gateway from
 * two threads at once corrupted the gateway's timer list (radio schedule v2, where robots
 * transmit in uplink slots; seen as SIGSEGV and "ran out of timers" under load).  Such a chunk
 * runs its robots in robot order on this thread, exactly as --threads 1 does, so the result
 * does not depend on the thread count.  A radio that is not busy at the chunk's start cannot
 * start an attempt inside it: try_start_tx() waits 130 us and a chunk is at most 125 us
 * (checked in main), and every other path to attempt_start() keeps busy set. */
static int any_robot_transmitting(void)
{
	for (int i = 0; i < H.n_robots; i++)
		if (H.robots[i].radio.busy)
			return 1;
	return 0;
}

static void run_all_robots(uint64_t target)
{
	if (W.n > 1 && !any_robot_transmitting()) {
		W.target = target;
		atomic_store_explicit(&W.done, 0, memory_order_relaxed);
		atomic_fetch_add_explicit(&W.go, 1, memory_order_acq_rel);
		run_robots(0, W.n, target);
		int spins = 0;
		while (atomic_load_explicit(&W.done, memory_order_acquire) < W.n - 1) {
			if (++spins > 200)
				sched_yield();
		}
	} else {
		run_robots(0, 1, target);
	}
	for (int i = 0; i < H.n_robots; i++) {
		logbuf *b = &H.robots[i].log;
		if (b->len && H.log)
			fwrite(b->p, 1, b->len, H.log);
		b->len = 0;
	}
}

static void start_workers(int n)
{
	W.n = n < 1 ? 1 : (n > MAX_THREADS ? MAX_THREADS : n);
	if (W.n > H.n_robots)
		W.n = H.n_robots > 0 ? H.n_robots : 1;
	for (int k = 1; k < W.n; k++)
		if (pthread_create(&W.th[k], NULL, worker, (void *)(intptr_t)k) != 0)
			die("cannot start a worker thread");
}

static void stop_workers(void)
{
	W.quit = 1;
	atomic_fetch_add_explicit(&W.go, 1, memory_order_acq_rel);
	for (int k = 1; k < W.n; k++)
		pthread_join(W.th[k], NULL);
}

static void usage(void)
{
	fprintf(stderr,
	        "usage: fil_harness --gateway G.elf --robot R.elf [--robots N] [--script FILE] [--log FILE]\n"
	        "                   [--until-ms T] [--pty] [--wall] [--chunk-us US] [--seed S]\n"
	        "                   [--loss ROBOT:DOWN:UP] [--ids 1,2,..] [--threads T] [--eeprom I:FILE]\n"
	        "                   [--physics [--physics-us US]] [--lockstep]\n");
	exit(2);
}

int main(int argc, char **argv)
{
	const char *gw_elf = NULL, *robot_elf = NULL, *script = NULL, *log_path = NULL;
	double until_ms = 0, chunk_us = 100;
	unsigned long long seed = 1;
	int want_pty = 0;
	H.n_robots = 1;
	H.pty = -1;
	struct { int robot, down, up; } losses[MAX_ROBOTS];
	int n_losses = 0;
	double phys_us = 2000;
	int n_threads = 1;
	int ids[MAX_ROBOTS], n_ids = 0;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		const char *v = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "--gateway") && v) { gw_elf = v; i++; }
		else if (!strcmp(a, "--robot") && v) { robot_elf = v; i++; }
		else if (!strcmp(a, "--robots") && v) { H.n_robots = atoi(v); i++; }
		else if (!strcmp(a, "--script") && v) { script = v; i++; }
		else if (!strcmp(a, "--log") && v) { log_path = v; i++; }
		else if (!strcmp(a, "--until-ms") && v) { until_ms = atof(v); i++; }
		else if (!strcmp(a, "--chunk-us") && v) { chunk_us = atof(v); i++; }
		else if (!strcmp(a, "--seed") && v) { seed = strtoull(v, NULL, 10); i++; }
		else if (!strcmp(a, "--loss") && v && n_losses < MAX_ROBOTS) {
			if (sscanf(v, "%d:%d:%d", &losses[n_losses].robot, &losses[n_losses].down, &losses[n_losses].up) != 3)
				die("--loss ROBOT:DOWN%%:UP%%, got '%s'", v);
			n_losses++;
			i++;
		}
		else if (!strcmp(a, "--eeprom") && v) {
			int idx = -1, off = 0;
			if (sscanf(v, "%d:%n", &idx, &off) != 1 || off == 0 || idx < 0 || idx >= MAX_ROBOTS || !v[off])
				die("--eeprom INDEX:FILE, got '%s'", v);
			H.eeprom[idx] = v + off;
			i++;
		}
		else if (!strcmp(a, "--pty")) want_pty = 1;
		else if (!strcmp(a, "--wall")) H.wall = 1;
		else if (!strcmp(a, "--lockstep")) H.lockstep = 1;
		else if (!strcmp(a, "--lockstep-us") && i + 1 < argc) H.turn_min = (uint64_t)strtoull(argv[++i], NULL, 10) * (F_CPU / 1000000u);
		else if (!strcmp(a, "--physics")) H.physics = 1;
		else if (!strcmp(a, "--threads") && v) { n_threads = atoi(v); i++; }
		else if (!strcmp(a, "--physics-us") && v) { phys_us = atof(v); i++; }
		else if (!strcmp(a, "--ids") && v) {
			char *q = (char *)v;
			n_ids = 0;
			while (*q && n_ids < MAX_ROBOTS) {
				ids[n_ids++] = (int)strtol(q, &q, 10);
				if (*q == ',') q++;
				else break;
			}
			i++;
		}
		else usage();
	}
	if (!gw_elf || (H.n_robots > 0 && !robot_elf))
		usage();
	if (H.n_robots < 0 || H.n_robots > MAX_ROBOTS)
		die("--robots must be 0..%d", MAX_ROBOTS);
	if (chunk_us < 1 || chunk_us > 125)
		die("--chunk-us must be 1..125 (the radio hand-over needs chunks <= 125 us)");
	for (int i = 0; i < H.n_robots; i++)
		H.ids[i] = i < n_ids ? ids[i] : (n_ids ? ids[n_ids - 1] + (i - n_ids + 1) : i);
	for (int i = 0; i < H.n_robots; i++)
		if (H.ids[i] < 0 || H.ids[i] > 31)
			die("--ids: robot ids are 0..31");
	if (phys_us < chunk_us || phys_us > 100000)
		die("--physics-us must be >= --chunk-us and <= 100000");
	H.tx_at_boundary = 1;
	/* our stdout is for the pty path; simavr's own printf goes to stderr */
	H.out_fd = dup(1);
	dup2(2, 1);
	avr_global_logger_set(quiet_logger);
	H.chunk = (uint64_t)(chunk_us * (F_CPU / 1000000u));
	H.until = (uint64_t)(until_ms * (F_CPU / 1000u));
	H.phys_period = (uint64_t)(phys_us * (F_CPU / 1000000u));
	H.phys_period -= H.phys_period % H.chunk;
	if (log_path) {
		H.log = strcmp(log_path, "-") == 0 ? fdopen(dup(H.out_fd), "w") : fopen(log_path, "w");
		if (!H.log)
			die("cannot write %s", log_path);
	}
	nrf_ether_init(&H.ether, seed);
	H.ether.on_event = on_radio;
	load_mcu(&H.gw, gw_elf, "gw", -1);
	setup_gateway_uart();
	static char names[MAX_ROBOTS][16];
	for (int i = 0; i < H.n_robots; i++) {
		snprintf(names[i], sizeof names[i], "r%d", i);
		load_mcu(&H.robots[i], robot_elf, names[i], i);
	}
	for (int i = 0; i < n_losses; i++) {
		if (losses[i].robot < 0 || losses[i].robot >= H.n_robots)
			die("--loss: no robot %d", losses[i].robot);
		H.ether.loss_down[losses[i].robot + 1] = (uint8_t)losses[i].down;
		H.ether.loss_up[losses[i].robot + 1] = (uint8_t)losses[i].up;
	}
	if (script)
		load_script(script);
	if (want_pty) {
		char path[256];
		H.pty = open_pty(path, sizeof path);
		dprintf(H.out_fd, "%s\n", path);
		wait_for_client();
	}
	start_workers(n_threads);
	const double wall0 = wall_now();
	uint64_t t = 0;
	for (;;) {
		const uint64_t next = t + H.chunk;
		if (H.until && t >= H.until)
			break;
		if (run_script(next))
			break;
		if (H.pty >= 0) {
			if (H.wall) {
				const double ahead = (double)t / F_CPU - (wall_now() - wall0);
				if (ahead > 0.001) {
					struct pollfd p = {.fd = H.pty, .events = POLLIN};
					poll(&p, 1, (int)(ahead * 1000));
				}
			}
			if (H.lockstep)
				lockstep_wait(t);
			pump_pty(t);
		}
		if (H.physics && t % H.phys_period == 0)
			physics_exchange(t);
		run_mcu(&H.gw, next);
		run_all_robots(next);
		for (int i = 0; i < H.n_robots; i++)
			check_pwm(&H.robots[i]);
		log_baud();
		flush_tx_log();
		flush_extra();
		t = next;
	}
	stop_workers();
	log_stack(&H.gw, t);
	for (int i = 0; i < H.n_robots; i++)
		log_stack(&H.robots[i], t);
	logf_(t, "end rx=%llu tx=%llu overruns=%llu wall_s=%.3f", (unsigned long long)H.rx_bytes,
	      (unsigned long long)H.tx_bytes, (unsigned long long)H.overruns, wall_now() - wall0);
	if (H.log)
		fclose(H.log);
	return 0;
}
