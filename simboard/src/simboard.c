/* simboard: the reference board (Arduino Mega 2560) emulated around the firmware's .elf.
 *
 *   simboard [options] FIRMWARE.elf
 *
 * simavr runs the image on an ATmega2560 at 16 MHz, paced to the wall clock (--speed X,
 * 0 = as fast as the host can). UART0 is the board's USB port: the host end of a pty (our
 * own, or an inherited pty master with --uart-fd N), paced by the AVR's UART itself, one
 * byte per frame time at the baud rate the firmware programmed. The relay pins (PORTA) are
 * watched at every register write and each change of the driven levels is reported with
 * its emulated time. The I2C bus carries an MPU-9250 (+AK8963) and an MS5837-30BA at
 * register level (sensors.c), fed from the control channel; A0 reads the battery through
 * the divider; the AVR watchdog resets the chip as the real one does.
 *
 * Side channels (one text line each):
 *   events, on stdout:   ready uart=PATH baud=B speed=X elf=PATH
 *                        pins T_US 0xLL           driven PORTA levels (DDRA & PORTA) changed
 *                        reset T_US CAUSE         power|watchdog|external|brownout
 *                        uart T_US BAUD           the firmware (re)programmed UART0
 *                        hang T_US                the CPU was stopped (control 'hang')
 *                        stats k=v ...            with --stats-every, and at exit
 *                        clock T_US               with --clock-every-us N: the board's time
 *                        exit REASON
 *   control, on stdin (or --control-fd N):
 *                        sensors AX AY AZ GX GY GZ MX MY MZ P_HPA T_C   (body axes; m/s^2, rad/s, gauss)
 *                        battery VOLTS
 *                        imu 0|1, baro 0|1       take a part off the bus / put it back
 *                        hang                     stop the CPU with interrupts off (a hung loop)
 *                        speed X                  change the pacing
 *                        stats                    print a stats line now
 *                        quit
 * Errors are one line "simboard: ..." on stderr and exit code 2.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_eeprom.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>
#include <simavr/sim_irq.h>

#include "sensors.h"

/* ATmega2560 data-space addresses (datasheet register summary; IO8 registers + 0x20). */
enum {
	R_MCUSR = 0x54, R_UCSR0A = 0xC0, R_UCSR0B = 0xC1, R_UCSR0C = 0xC2, R_UBRR0L = 0xC4, R_UBRR0H = 0xC5, R_TWCR = 0xBC,
};
#define F_CPU_HZ 16000000u
#define SLICE_CYCLES 16000u /* 1 ms of emulated time between looks at the host side */
#define RX_RING 65536
#define TX_RING 65536
#define TX_HOLD_BYTES 4096  /* what the USB-serial side holds for a reader that is behind */
/* PC -> board: the USB-serial chip takes what its buffer has room for and NAKs the rest, so
 * a PC that writes faster than the line waits (its write blocks); nothing is lost on USB. */
#define RX_HOLD_BYTES 512

typedef struct ring_t {
	uint8_t *buf;
	size_t size, head, len;
} ring_t;

static int ring_push(ring_t *r, uint8_t b)
{
	if (r->len == r->size)
		return 0;
	r->buf[(r->head + r->len) % r->size] = b;
	r->len++;
	return 1;
}

static int ring_pop(ring_t *r, uint8_t *b)
{
	if (!r->len)
		return 0;
	*b = r->buf[r->head];
	r->head = (r->head + 1) % r->size;
	r->len--;
	return 1;
}

static struct {
	avr_t *avr;
	const char *elf;
	double speed;          /* emulated / wall; 0 = unpaced */
	double duration_s;     /* emulated seconds, 0 = forever */
	double stats_every_s;
	uint64_t clock_every_us; /* print "clock T_US" this often (the model follows the board's clock) */
	uint64_t next_clock_us;
	int uart_fd;           /* host end of UART0 */
	int own_slave_fd;      /* our pty's slave, held open so the line never closes */
	char uart_path[256];
	int control_fd;
	int control_eof;
	double uart_hup_until;
	char control_line[512];
	size_t control_len;
	ring_t rx, tx;
	avr_irq_t *uart_in;
	avr_uart_t *uart;
	uint32_t avr_baud;     /* what the firmware programmed */
	uint64_t cycles_per_byte;
	int xoff;              /* simavr's RX fifo full */
	uint8_t port_a, ddr_a, level_a;
	int reset_pending;
	int hang;
	avr_run_t run_fn;
	void (*core_reset)(avr_t *);
	sensor_truth_t truth;
	i2c_bus_t *bus;
	avr_irq_t *adc0;
	double battery_V, divider;
	const char *eeprom_path;
	volatile sig_atomic_t stop_signal;
	const char *stop_reason;
	/* figures */
	uint64_t tx_bytes, rx_bytes, rx_lost, tx_lost, resets, pin_changes, garbled;
	double wall0, emu0_s;
	double wall_start;      /* when the run began (speed over the whole run) */
	uint64_t behind;        /* times the wall clock was > 0.2 s ahead: the host could not keep up */
} g;

static void fail(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	fputs("simboard: ", stderr);
	vfprintf(stderr, fmt, ap);
	fputc('\n', stderr);
	va_end(ap);
	exit(2);
}

static double wall_now(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static uint64_t t_us(void) { return g.avr->cycle / (F_CPU_HZ / 1000000u); }
static double emu_s(void) { return (double)g.avr->cycle / F_CPU_HZ; }

static void event(const char *fmt, ...)
{
	va_list ap;
	va_start(ap, fmt);
	vfprintf(stdout, fmt, ap);
	fputc('\n', stdout);
	fflush(stdout);
	va_end(ap);
}

/* simavr's messages: errors go to stderr once each, the rest is noise for a user. */
static void logger(avr_t *avr, const int level, const char *fmt, va_list ap)
{
	(void)avr;
	if (level > LOG_ERROR)
		return;
	if (strstr(fmt, "RX buffer overrun"))
		return; /* counted (rx_lost), not printed per byte */
	fputs("simboard: avr: ", stderr);
	vfprintf(stderr, fmt, ap);
}

/* ---- relay pins -------------------------------------------------------------------- */

static void pins_update(void)
{
	uint8_t level = g.port_a & g.ddr_a; /* an input pin drives no relay coil */
	if (level != g.level_a) {
		g.level_a = level;
		g.pin_changes++;
		event("pins %llu 0x%02x", (unsigned long long)t_us(), level);
	}
}

static void porta_port_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	g.port_a = (uint8_t)value;
	pins_update();
}

static void porta_ddr_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	g.ddr_a = (uint8_t)value; /* raised before the register is written: use the value */
	pins_update();
}

/* ---- UART0 ------------------------------------------------------------------------- */

/* The AVR's UART as programmed: baud from UBRR0/U2X0, frame bits from UCSR0C. simavr
 * counts a parity bit in every frame; the real USART sends one only with UPM set, so the
 * frame time is recomputed here (10 bits for 8N1: 11,765 bytes/s at UBRR 16, U2X). */
static avr_uart_t *uart0(void)
{
	for (avr_io_t *io = g.avr->io_port; io; io = io->next)
		if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
			return (avr_uart_t *)io;
	return NULL;
}

static void uart_reconfigure(void)
{
	uint8_t *d = g.avr->data;
	uint32_t ubrr = d[R_UBRR0L] | ((uint32_t)(d[R_UBRR0H] & 0x0F) << 8);
	uint32_t cycles_per_bit = (ubrr + 1) * ((d[R_UCSR0A] & 0x02) ? 8 : 16);
	static const int databits[8] = {5, 6, 7, 8, 8, 8, 8, 9};
	int ucsz = ((d[R_UCSR0C] >> 1) & 3) | ((d[R_UCSR0B] & 0x04) ? 4 : 0);
	int bits = 1 + databits[ucsz] + (((d[R_UCSR0C] >> 4) & 3) ? 1 : 0) + ((d[R_UCSR0C] & 0x08) ? 2 : 1);
	g.cycles_per_byte = (uint64_t)cycles_per_bit * bits;
	uint32_t baud = F_CPU_HZ / cycles_per_bit;
	avr_uart_t *u = uart0();
	if (u)
		u->cycles_per_byte = g.cycles_per_byte;
	if (baud != g.avr_baud) {
		g.avr_baud = baud;
		event("uart %llu %u", (unsigned long long)t_us(), baud);
	}
}

static void ubrr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	(void)avr; (void)addr; (void)v; (void)param;
	uart_reconfigure(); /* runs after simavr's own handler (registered first) */
}

/* simavr 1.6 keeps TWINT set when the firmware writes a one to it (the vector is
 * "sticky"), so a polled TWI driver would see every operation finish at once. On the chip
 * writing one clears the flag; the status timer sets it again when the bus operation ends
 * (the fix upstream simavr made after 1.6). Runs after simavr's own TWCR handler. */
static void twcr_write(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
	(void)param;
	if (v & 0x80)
		avr->data[addr] &= (uint8_t)~0x80;
}

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	g.tx_bytes++;
	if (!ring_push(&g.tx, (uint8_t)value))
		g.tx_lost++;
}

static void uart_xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	g.xoff = value != 0;
}

/* One byte onto the AVR's RX line per frame time: the USB-serial chip sends back to back
 * at the line rate whatever the PC wrote, and does not wait for the firmware. */
static avr_cycle_count_t rx_feed(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr; (void)param;
	uint8_t b;
	if (!ring_pop(&g.rx, &b))
		return 0;
	g.rx_bytes++;
	/* The USART holds two received bytes and a third in its shift register; simavr's
	 * receiver holds 64. A byte arriving while three wait unread is an overrun on the chip
	 * (DOR): lost, and counted, as the firmware's RX interrupt came too late. */
	avr_uart_t *u = g.uart;
	unsigned waiting = u ? ((unsigned)(u->input.write + uart_fifo_fifo_size) - u->input.read) & (uart_fifo_fifo_size - 1) : 0;
	if (g.xoff || waiting >= 3)
		g.rx_lost++;
	else
		avr_raise_irq(g.uart_in, b);
	return g.rx.len ? when + g.cycles_per_byte : 0;
}

static uint32_t host_baud(void)
{
	struct termios t;
	if (tcgetattr(g.uart_fd, &t) != 0)
		return 0;
	static const struct { speed_t s; uint32_t b; } map[] = {
		{B1200, 1200}, {B2400, 2400}, {B4800, 4800}, {B9600, 9600}, {B19200, 19200}, {B38400, 38400},
		{B57600, 57600}, {B115200, 115200}, {B230400, 230400}, {B460800, 460800}, {B500000, 500000},
		{B921600, 921600}, {B1000000, 1000000},
	};
	speed_t s = cfgetospeed(&t);
	for (size_t i = 0; i < sizeof map / sizeof map[0]; i++)
		if (map[i].s == s)
			return map[i].b;
	return 0;
}

/* What a UART at rx_baud decodes from bytes sent back to back at tx_baud (8N1): the
 * garbage a PC at the wrong --baud reads, and what the AVR makes of its bytes. */
static size_t resample(const uint8_t *in, size_t n, uint32_t tx_baud, uint32_t rx_baud, uint8_t *out)
{
	size_t nbits = n * 10, k = 0;
	double tt = 1.0 / tx_baud, tr = 1.0 / rx_baud;
#define LEVEL(t) ({ double _t = (t); size_t _i = (size_t)(_t / tt); \
	_i < nbits ? ((_i % 10) == 0 ? 0 : (_i % 10) == 9 ? 1 : (in[_i / 10] >> ((_i % 10) - 1)) & 1) : 1; })
	double t = 0.0, end = nbits * tt;
	size_t i = 0;
	while (t < end) {
		i = (size_t)(t / tt) > i ? (size_t)(t / tt) : i;
		while (i < nbits && !(LEVEL(i * tt) == 0 && (i == 0 || LEVEL((i - 1) * tt) == 1)))
			i++;
		if (i >= nbits)
			break;
		double edge = i * tt;
		if (LEVEL(edge + 0.5 * tr) != 0) {
			t = edge + tt;
			i++;
			continue;
		}
		uint8_t byte = 0;
		for (int b = 0; b < 8; b++)
			byte |= (uint8_t)(LEVEL(edge + (1.5 + b) * tr) << b);
		if (LEVEL(edge + 9.5 * tr) == 1)
			out[k++] = byte;
		t = edge + 9.5 * tr;
	}
#undef LEVEL
	return k;
}

static int baud_mismatch(uint32_t *hb)
{
	*hb = host_baud();
	if (!*hb || !g.avr_baud)
		return 0;
	double r = (double)g.avr_baud / *hb;
	return r < 0.95 || r > 1.05; /* a UART tolerates a few per cent */
}

static void uart_host_io(void)
{
	uint8_t buf[4096], garbled[4096];
	uint32_t hb;
	int mismatch = baud_mismatch(&hb);
	/* PC -> board, as much as the USB-serial chip has room for (the rest waits in the pty) */
	for (;;) {
		size_t room = g.rx.len < RX_HOLD_BYTES ? RX_HOLD_BYTES - g.rx.len : 0;
		if (room == 0)
			break;
		ssize_t n = read(g.uart_fd, buf, room < sizeof buf ? room : sizeof buf);
		if (n <= 0)
			break;
		const uint8_t *p = buf;
		size_t len = (size_t)n;
		if (mismatch) {
			len = resample(buf, len, hb, g.avr_baud, garbled);
			p = garbled;
			g.garbled += (size_t)n;
		}
		for (size_t i = 0; i < len; i++)
			if (!ring_push(&g.rx, p[i]))
				g.rx_lost++;
	}
	if (g.rx.len && g.cycles_per_byte && avr_cycle_timer_status(g.avr, rx_feed, NULL) == 0)
		avr_cycle_timer_register(g.avr, g.cycles_per_byte, rx_feed, NULL);
	/* board -> PC */
	while (g.tx.len) {
		size_t n = 0;
		while (n < sizeof buf && ring_pop(&g.tx, &buf[n]))
			n++;
		const uint8_t *p = buf;
		size_t len = n;
		if (mismatch) {
			len = resample(buf, n, g.avr_baud, hb, garbled);
			p = garbled;
		}
		ssize_t w = len ? write(g.uart_fd, p, len) : 0;
		size_t done = w > 0 ? (size_t)w : 0;
		if (done < len) {
			/* The PC is not reading: hold a little, as the USB-serial chip would, then lose. */
			for (size_t i = done; i < len; i++)
				if (g.tx.len >= TX_HOLD_BYTES || !ring_push(&g.tx, p[i]))
					g.tx_lost++;
			break;
		}
	}
}

/* ---- reset, watchdog, hang ------------------------------------------------------------ */

static void board_reset(avr_t *avr)
{
	if (g.core_reset)
		g.core_reset(avr);
	/* Every I/O register is zero after a reset: the relay pins are inputs, undriven. */
	g.port_a = g.ddr_a = 0;
	pins_update();
	g.hang = 0;
	g.reset_pending = 1;
}

static void after_reset(void)
{
	g.reset_pending = 0;
	g.resets++;
	uint8_t mcusr = g.avr->data[R_MCUSR];
	const char *cause = (mcusr & 0x08) ? "watchdog" : (mcusr & 0x04) ? "brownout" : (mcusr & 0x02) ? "external" : "power";
	event("reset %llu %s", (unsigned long long)t_us(), cause);
	avr_raise_irq(g.adc0, 0xFFFF); /* force a change notification */
	avr_raise_irq(g.adc0, (uint32_t)lrint(g.battery_V / g.divider * 1000.0));
	g.avr_baud = 0;
}

/* A hung CPU: no instruction runs and interrupts are off, but time passes, the UART
 * shifts out what it holds and the watchdog counts down to its reset. */
static void hang_step(uint64_t until)
{
	avr_cycle_count_t next = avr_cycle_timer_process(g.avr);
	uint64_t step = next ? next : 1;
	if (g.avr->cycle + step > until)
		step = until > g.avr->cycle ? until - g.avr->cycle : 1;
	g.avr->cycle += step;
	if (g.avr->run != g.run_fn) { /* the watchdog fired: its callback resets the chip */
		g.hang = 0;
		avr_run(g.avr);
	}
}

static void no_sleep(avr_t *avr, avr_cycle_count_t how_long)
{
	(void)avr; (void)how_long; /* pacing is the run loop's, not simavr's usleep */
}

/* ---- battery ---------------------------------------------------------------------------- */

static void set_battery(double volts)
{
	g.battery_V = volts;
	double mv = volts / g.divider * 1000.0;
	if (mv > 5000.0) mv = 5000.0; /* the pin clamps at AVCC */
	if (mv < 0.0) mv = 0.0;
	avr_raise_irq(g.adc0, (uint32_t)lrint(mv));
}

/* ---- EEPROM ---------------------------------------------------------------------------- */

static void eeprom_io(int save)
{
	if (!g.eeprom_path)
		return;
	static uint8_t ee[4096];
	avr_eeprom_desc_t d = {.ee = ee, .offset = 0, .size = sizeof ee};
	if (save) {
		/* simavr 1.6 copies into d.ee and returns -1 even when it worked: no return check */
		if (avr_ioctl(g.avr, AVR_IOCTL_EEPROM_GET, &d) == -2)
			return;
		char tmp[512];
		snprintf(tmp, sizeof tmp, "%s.tmp", g.eeprom_path);
		FILE *f = fopen(tmp, "wb");
		if (!f)
			return;
		size_t ok = fwrite(d.ee, 1, sizeof ee, f);
		fclose(f);
		if (ok == sizeof ee)
			rename(tmp, g.eeprom_path);
		return;
	}
	FILE *f = fopen(g.eeprom_path, "rb");
	if (!f)
		return; /* a fresh board: erased EEPROM (0xFF) */
	size_t n = fread(ee, 1, sizeof ee, f);
	fclose(f);
	if (n != sizeof ee)
		fail("--eeprom %s: %zu bytes, an ATmega2560's EEPROM is 4096", g.eeprom_path, n);
	avr_ioctl(g.avr, AVR_IOCTL_EEPROM_SET, &d);
}

/* ---- control channel --------------------------------------------------------------------- */

static void print_stats(void)
{
	const sensor_stats_t *s = i2c_bus_stats(g.bus);
	double wall = wall_now() - g.wall0, emu = emu_s() - g.emu0_s;
	double run_wall = wall_now() - g.wall_start;
	event("stats t_us=%llu run_wall_s=%.3f run_speed=%.4f behind=%llu wall_s=%.3f emu_s=%.3f speed=%.3f tx_bytes=%llu rx_bytes=%llu rx_lost=%llu tx_lost=%llu "
	      "garbled=%llu resets=%llu pin_changes=%llu i2c_transactions=%llu i2c_nacks=%llu imu_bytes=%llu "
	      "mag_bytes=%llu baro_reads=%llu baro_early=%llu",
	      (unsigned long long)t_us(), run_wall, run_wall > 0 ? emu_s() / run_wall : 0.0, (unsigned long long)g.behind,
	      wall, emu, wall > 0 ? emu / wall : 0.0,
	      (unsigned long long)g.tx_bytes, (unsigned long long)g.rx_bytes, (unsigned long long)g.rx_lost,
	      (unsigned long long)g.tx_lost, (unsigned long long)g.garbled, (unsigned long long)g.resets,
	      (unsigned long long)g.pin_changes, (unsigned long long)s->transactions, (unsigned long long)s->nacked,
	      (unsigned long long)s->imu_reads, (unsigned long long)s->mag_reads, (unsigned long long)s->baro_reads,
	      (unsigned long long)s->baro_early);
}

static void control_command(char *line)
{
	char *save = NULL;
	char *cmd = strtok_r(line, " \t\r", &save);
	if (!cmd)
		return;
	double v[11];
	int n = 0;
	char *tok;
	while (n < 11 && (tok = strtok_r(NULL, " \t\r", &save))) {
		char *end;
		v[n] = strtod(tok, &end);
		if (*end || !isfinite(v[n])) {
			fprintf(stderr, "simboard: control: '%s' is not a finite number, line ignored\n", tok);
			return;
		}
		n++;
	}
	if (!strcmp(cmd, "sensors") && n == 11) {
		for (int i = 0; i < 3; i++) {
			g.truth.acc_m_s2[i] = v[i];
			g.truth.gyro_rad_s[i] = v[3 + i];
			g.truth.mag_gauss[i] = v[6 + i];
		}
		g.truth.press_hPa = v[9];
		g.truth.temp_degC = v[10];
	} else if (!strcmp(cmd, "battery") && n == 1) {
		set_battery(v[0]);
	} else if (!strcmp(cmd, "hang") && n == 0) {
		g.hang = 1;
		event("hang %llu", (unsigned long long)t_us());
	} else if (!strcmp(cmd, "speed") && n == 1 && v[0] >= 0) {
		g.speed = v[0];
		g.wall0 = wall_now();
		g.emu0_s = emu_s();
	} else if (!strcmp(cmd, "stats") && n == 0) {
		print_stats();
	} else if (!strcmp(cmd, "quit") && n == 0) {
		g.stop_reason = "quit";
	} else {
		fprintf(stderr, "simboard: control: unknown command or wrong arguments: %s (%d numbers)\n", cmd, n);
	}
}

static int imu_on = 1, baro_on = 1;

static void control_io(void)
{
	if (g.control_fd < 0 || g.control_eof)
		return;
	char buf[4096];
	for (;;) {
		ssize_t n = read(g.control_fd, buf, sizeof buf);
		if (n == 0) {
			g.control_eof = 1;
			return;
		}
		if (n < 0)
			return;
		for (ssize_t i = 0; i < n; i++) {
			char c = buf[i];
			if (c == '\n') {
				g.control_line[g.control_len] = 0;
				char *line = g.control_line;
				if (!strncmp(line, "imu ", 4) || !strncmp(line, "baro ", 5)) {
					int on = atoi(strchr(line, ' ') + 1) != 0;
					if (line[0] == 'i') imu_on = on; else baro_on = on;
					i2c_bus_set_present(g.bus, imu_on, baro_on);
				} else {
					control_command(line);
				}
				g.control_len = 0;
			} else if (g.control_len + 1 < sizeof g.control_line) {
				g.control_line[g.control_len++] = c;
			}
		}
	}
}

/* ---- main ---------------------------------------------------------------------------------- */

static void on_signal(int sig) { g.stop_signal = sig; }

static void usage(void)
{
	fprintf(stderr,
	        "usage: simboard [--uart-fd N] [--speed X] [--duration S] [--no-imu] [--no-baro] [--battery V]\n"
	        "                [--divider R] [--eeprom FILE] [--control-fd N] [--stats-every S]\n"
	        "                [--clock-every-us N] FIRMWARE.elf\n"
	        "       simboard --selftest\n");
}

static double num_arg(const char *opt, const char *text, double lo)
{
	char *end;
	double v = strtod(text ? text : "", &end);
	if (!text || *end || !isfinite(v) || v < lo)
		fail("%s wants a number >= %g, got '%s'", opt, lo, text ? text : "");
	return v;
}

static int selftest(void)
{
	uint16_t prom[8];
	ms5837_prom(prom);
	int ok = 1;
	if (ms5837_crc4(prom) != (prom[0] >> 12)) ok = 0;
	int32_t p, t;
	/* The datasheet's worked example: D1 4958179, D2 6815414 -> 19.81 degC, 3999.8 mbar
	 * (first order; the second order shifts it slightly). */
	ms5837_compensate(prom, 4958179, 6815414, &p, &t);
	printf("ms5837 example: P %d (0.1 mbar) T %d (0.01 C)\n", p, t);
	if (abs(t - 1981) > 5 || abs(p - 39998) > 30) ok = 0;
	for (double hpa = 900; hpa <= 4000; hpa += 137.5)
		for (double c = -5; c <= 35; c += 7.5) {
			uint32_t d1, d2;
			ms5837_raw_for(prom, hpa, c, &d1, &d2);
			ms5837_compensate(prom, d1, d2, &p, &t);
			if (abs(p - (int32_t)lrint(hpa * 10)) > 1 || abs(t - (int32_t)lrint(c * 100)) > 1) {
				printf("inverse off at %.1f hPa %.1f C: P %d T %d\n", hpa, c, p, t);
				ok = 0;
			}
		}
	printf("selftest %s\n", ok ? "ok" : "FAILED");
	return ok ? 0 : 1;
}

int main(int argc, char **argv)
{
	g.speed = 1.0;
	g.uart_fd = -1;
	g.own_slave_fd = -1;
	g.control_fd = 0;
	g.battery_V = 12.0;
	g.divider = 4.0; /* 30 k / 10 k: firmware/INTERFACE.md, Battery */
	/* A still vehicle, level, heading north, 1 m down in fresh water at 20 degC. */
	g.truth = (sensor_truth_t){.acc_m_s2 = {0, 0, -9.80665}, .gyro_rad_s = {0, 0, 0},
	                           .mag_gauss = {0.18, 0.05, -0.55}, .press_hPa = 1013.25 + 98.1, .temp_degC = 20.0};
	int imu = 1, baro = 1;
	for (int i = 1; i < argc; i++) {
		const char *a = argv[i];
		const char *next = i + 1 < argc ? argv[i + 1] : NULL;
		if (!strcmp(a, "--selftest")) return selftest();
		else if (!strcmp(a, "--uart-fd")) { g.uart_fd = (int)num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--speed")) { g.speed = num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--duration")) { g.duration_s = num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--stats-every")) { g.stats_every_s = num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--clock-every-us")) { g.clock_every_us = (uint64_t)num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--battery")) { g.battery_V = num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--divider")) { g.divider = num_arg(a, next, 1); i++; }
		else if (!strcmp(a, "--control-fd")) { g.control_fd = (int)num_arg(a, next, 0); i++; }
		else if (!strcmp(a, "--eeprom")) { if (!next) fail("--eeprom wants a file"); g.eeprom_path = next; i++; }
		else if (!strcmp(a, "--no-imu")) imu = 0;
		else if (!strcmp(a, "--no-baro")) baro = 0;
		else if (!strcmp(a, "-h") || !strcmp(a, "--help")) { usage(); return 0; }
		else if (a[0] == '-') fail("unknown option %s (see simboard --help)", a);
		else if (g.elf) fail("one firmware image only, got %s and %s", g.elf, a);
		else g.elf = a;
	}
	if (!g.elf)
		fail("no firmware image (.elf) given (see simboard --help)");
	if (access(g.elf, R_OK) != 0)
		fail("cannot read firmware image %s: %s", g.elf, strerror(errno));
	imu_on = imu;
	baro_on = baro;
	prctl(PR_SET_PDEATHSIG, SIGTERM); /* a launcher that dies takes its board with it */
	signal(SIGTERM, on_signal);
	signal(SIGINT, on_signal);
	signal(SIGHUP, on_signal);
	signal(SIGPIPE, SIG_IGN);
	setvbuf(stdout, NULL, _IOLBF, 0);

	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	avr_global_logger_set(logger);
	if (elf_read_firmware(g.elf, &fw) != 0)
		fail("%s is not an AVR ELF image simavr can load", g.elf);
	if (fw.mmcu[0] && strcmp(fw.mmcu, "atmega2560"))
		fail("%s is built for %s, the board is an atmega2560", g.elf, fw.mmcu);
	g.avr = avr_make_mcu_by_name("atmega2560");
	if (!g.avr)
		fail("this simavr has no atmega2560 core");
	avr_init(g.avr);
	g.avr->log = LOG_ERROR;
	avr_load_firmware(g.avr, &fw);
	g.avr->frequency = F_CPU_HZ;
	g.avr->vcc = g.avr->avcc = g.avr->aref = 5000;
	g.avr->sleep = no_sleep;
	g.run_fn = g.avr->run;
	g.core_reset = g.avr->reset;
	g.avr->reset = board_reset;

	uint32_t flags = 0; /* no console echo of UART lines, no usleep in the status reads */
	avr_ioctl(g.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
	g.uart_in = avr_io_getirq(g.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	g.uart = uart0();
	avr_irq_register_notify(avr_io_getirq(g.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_hook, NULL);
	avr_irq_register_notify(avr_io_getirq(g.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), uart_xoff_hook, NULL);
	avr_register_io_write(g.avr, R_UBRR0L, ubrr_write, NULL);
	avr_register_io_write(g.avr, R_TWCR, twcr_write, NULL);
	avr_irq_register_notify(avr_io_getirq(g.avr, AVR_IOCTL_IOPORT_GETIRQ('A'), IOPORT_IRQ_REG_PORT), porta_port_hook, NULL);
	avr_irq_register_notify(avr_io_getirq(g.avr, AVR_IOCTL_IOPORT_GETIRQ('A'), IOPORT_IRQ_DIRECTION_ALL), porta_ddr_hook,
	                        NULL);
	g.adc0 = avr_io_getirq(g.avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0);
	g.bus = i2c_bus_attach(g.avr, &g.truth, imu, baro);
	if (!g.uart_in || !g.adc0 || !g.bus)
		fail("simavr's atmega2560 lacks a UART0, ADC or TWI irq");
	set_battery(g.battery_V);
	eeprom_io(0);

	g.rx = (ring_t){.buf = malloc(RX_RING), .size = RX_RING};
	g.tx = (ring_t){.buf = malloc(TX_RING), .size = TX_RING};
	if (g.uart_fd < 0) {
		int master, slave;
		if (openpty(&master, &slave, g.uart_path, NULL, NULL) != 0)
			fail("cannot make a pty: %s", strerror(errno));
		struct termios t;
		tcgetattr(slave, &t);
		cfmakeraw(&t);
		cfsetispeed(&t, B115200);
		cfsetospeed(&t, B115200);
		tcsetattr(slave, TCSANOW, &t);
		g.uart_fd = master;
		g.own_slave_fd = slave;
	} else {
		if (fcntl(g.uart_fd, F_GETFD) < 0)
			fail("--uart-fd %d: not an open file descriptor", g.uart_fd);
		const char *name = ptsname(g.uart_fd);
		snprintf(g.uart_path, sizeof g.uart_path, "%s", name ? name : "fd");
	}
	fcntl(g.uart_fd, F_SETFL, fcntl(g.uart_fd, F_GETFL) | O_NONBLOCK);
	if (g.control_fd >= 0 && fcntl(g.control_fd, F_SETFL, fcntl(g.control_fd, F_GETFL) | O_NONBLOCK) < 0)
		g.control_fd = -1;

	event("ready uart=%s speed=%g elf=%s imu=%d baro=%d", g.uart_path, g.speed, g.elf, imu, baro);
	event("reset 0 power");
	g.resets = 1;
	g.wall0 = g.wall_start = wall_now();
	g.emu0_s = 0.0;
	double next_stats = g.stats_every_s > 0 ? g.stats_every_s : INFINITY;
	while (!g.stop_reason && !g.stop_signal) {
		uint64_t until = g.avr->cycle + SLICE_CYCLES;
		while (g.avr->cycle < until) {
			if (g.hang) {
				hang_step(until);
			} else {
				int st = avr_run(g.avr);
				if (st == cpu_Done || st == cpu_Crashed) {
					/* Stopped for good (sleep with interrupts off, a crash): on the
					 * board that is a hang the watchdog ends, if the firmware set it. */
					g.hang = 1;
					event("hang %llu %s", (unsigned long long)t_us(), st == cpu_Done ? "sleep-cli" : "crashed");
				}
			}
			if (g.reset_pending)
				after_reset();
		}
		uart_host_io();
		control_io();
		if (g.clock_every_us && t_us() >= g.next_clock_us) {
			event("clock %llu", (unsigned long long)t_us());
			g.next_clock_us = t_us() + g.clock_every_us;
		}
		double e = emu_s();
		if (g.duration_s > 0 && e >= g.duration_s) {
			g.stop_reason = "duration reached";
			break;
		}
		if (e >= next_stats) {
			print_stats();
			next_stats += g.stats_every_s;
		}
		if (g.speed > 0) {
			double due = g.wall0 + (e - g.emu0_s) / g.speed;
			double now = wall_now();
			if (now - due > 0.2) { /* cannot keep up: run flat out, never jump the clock */
				g.behind++;
				g.wall0 = now;
				g.emu0_s = e;
			}
			while (now < due) {
				/* Sleep to the wall clock; input that arrives meanwhile is taken in at
				 * once (the AVR sees it as emulated time reaches it). */
				struct pollfd fds[2];
				int nfds = 0, ui = -1, ci = -1;
				if (now >= g.uart_hup_until && g.rx.len < RX_HOLD_BYTES) {
					fds[nfds] = (struct pollfd){.fd = g.uart_fd, .events = POLLIN};
					ui = nfds++;
				}
				if (g.control_fd >= 0 && !g.control_eof) {
					fds[nfds] = (struct pollfd){.fd = g.control_fd, .events = POLLIN};
					ci = nfds++;
				}
				double wait = due - now;
				struct timespec ts = {(time_t)wait, (long)((wait - (time_t)wait) * 1e9)};
				int r = ppoll(fds, nfds, &ts, NULL);
				if (r > 0) {
					if (ui >= 0 && (fds[ui].revents & POLLHUP))
						g.uart_hup_until = wall_now() + 0.05; /* nobody holds the slave end */
					if (ui >= 0 && (fds[ui].revents & POLLIN))
						uart_host_io();
					if (ci >= 0 && fds[ci].revents)
						control_io();
				}
				now = wall_now();
			}
		}
	}
	uart_host_io();
	eeprom_io(1);
	print_stats();
	event("exit %s", g.stop_signal ? strsignal(g.stop_signal) : g.stop_reason);
	return 0;
}
