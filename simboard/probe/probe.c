/* probe.elf: a small ATmega2560 program that exercises simboard's peripherals one by one,
 * so the emulator is tested on its own, independently of the ROV firmware.
 *
 * UART0 at 115200 (U2X, UBRR 16, as the Arduino core sets it). At boot it sends
 * 'R', MCUSR. Then, per received byte:
 *   'P' x      PORTA = x (DDRA is all outputs)         -> 'p'
 *   'I' a r    read register r of I2C address a         -> 'i', value (0xEE on NACK)
 *   'J' a r v  write v to register r of I2C address a   -> 'j', 1 ACKed / 0 NACK
 *   'M' a c    write command byte c to address a        -> 'm', ack
 *   'N' a n    read n (<= 8) bytes from address a       -> 'n', ack, bytes
 *   'E' a c    command c to address a, then at once ADC READ (0x00) and 3 bytes
 *                                                       -> 'e', ack, 3 bytes (a conversion
 *                                                          not finished yet reads 0)
 *   'A'        ADC0 (AVCC reference)                    -> 'a', low, high
 *   'S' n      send n * 256 bytes 0x00..0xFF back to back (pacing test)
 *   'W'        watchdog on at 60 ms, then a hung loop   (-> reset, 'R' MCUSR again)
 *   'w'        watchdog on at 60 ms, kept fed by the main loop
 *   anything else is echoed.
 */
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/wdt.h>
#include <stdint.h>

static uint8_t mcusr_at_boot __attribute__((section(".noinit")));

void early(void) __attribute__((naked, used, section(".init3")));
void early(void)
{
	mcusr_at_boot = MCUSR;
	MCUSR = 0;
	wdt_disable();
}

static void tx(uint8_t b)
{
	while (!(UCSR0A & (1 << UDRE0)))
		;
	UDR0 = b;
}

static int feed;

static uint8_t rx(void)
{
	while (!(UCSR0A & (1 << RXC0)))
		if (feed)
			wdt_reset();
	return UDR0;
}

/* TWI master, polled, every wait bounded. */
static uint8_t twi_wait(void)
{
	for (uint16_t i = 0; i < 20000; i++)
		if (TWCR & (1 << TWINT))
			return TWSR & 0xF8;
	return 0xFF;
}

static uint8_t twi_start(uint8_t sla)
{
	TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWEN);
	twi_wait();
	TWDR = sla;
	TWCR = (1 << TWINT) | (1 << TWEN);
	uint8_t s = twi_wait();
	return s == 0x18 || s == 0x40; /* SLA+W or SLA+R ACKed */
}

static uint8_t twi_write(uint8_t b)
{
	TWDR = b;
	TWCR = (1 << TWINT) | (1 << TWEN);
	return twi_wait() == 0x28;
}

static uint8_t twi_read(uint8_t ack)
{
	TWCR = (1 << TWINT) | (1 << TWEN) | (ack ? (1 << TWEA) : 0);
	twi_wait();
	return TWDR;
}

static void twi_stop(void) { TWCR = (1 << TWINT) | (1 << TWSTO) | (1 << TWEN); }

int main(void)
{
	UCSR0A = 1 << U2X0;
	UBRR0H = 0;
	UBRR0L = 16;
	UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
	UCSR0B = (1 << RXEN0) | (1 << TXEN0);
	TWSR = 0;
	TWBR = 12; /* 400 kHz */
	ADMUX = 1 << REFS0;
	ADCSRA = (1 << ADEN) | 7;
	DDRA = 0xFF;
	PORTA = 0;
	tx('R');
	tx(mcusr_at_boot);
	for (;;) {
		uint8_t c = rx();
		if (c == 'P') {
			PORTA = rx();
			tx('p');
		} else if (c == 'I') {
			uint8_t a = rx(), r = rx(), v = 0xEE;
			if (twi_start(a << 1) && twi_write(r) && twi_start((a << 1) | 1))
				v = twi_read(0);
			twi_stop();
			tx('i');
			tx(v);
		} else if (c == 'J') {
			uint8_t a = rx(), r = rx(), v = rx();
			uint8_t ok = twi_start(a << 1) && twi_write(r) && twi_write(v);
			twi_stop();
			tx('j');
			tx(ok);
		} else if (c == 'M') {
			uint8_t a = rx(), cmd = rx();
			uint8_t ok = twi_start(a << 1) && twi_write(cmd);
			twi_stop();
			tx('m');
			tx(ok);
		} else if (c == 'N') {
			uint8_t a = rx(), n = rx(), buf[8];
			if (n > 8)
				n = 8;
			uint8_t ok = twi_start((a << 1) | 1);
			for (uint8_t i = 0; i < n; i++)
				buf[i] = ok ? twi_read(i + 1 < n) : 0;
			twi_stop();
			tx('n');
			tx(ok);
			for (uint8_t i = 0; i < n; i++)
				tx(buf[i]);
		} else if (c == 'E') {
			uint8_t a = rx(), cmd = rx(), b[3] = {0, 0, 0};
			uint8_t ok = twi_start(a << 1) && twi_write(cmd);
			twi_stop();
			ok = ok && twi_start(a << 1) && twi_write(0x00);
			twi_stop();
			ok = ok && twi_start((a << 1) | 1);
			for (uint8_t i = 0; i < 3; i++)
				b[i] = ok ? twi_read(i < 2) : 0;
			twi_stop();
			tx('e');
			tx(ok);
			for (uint8_t i = 0; i < 3; i++)
				tx(b[i]);
		} else if (c == 'A') {
			ADCSRA |= 1 << ADSC;
			for (uint16_t i = 0; i < 60000 && (ADCSRA & (1 << ADSC)); i++)
				;
			uint8_t lo = ADCL, hi = ADCH;
			tx('a');
			tx(lo);
			tx(hi);
		} else if (c == 'S') {
			uint8_t n = rx();
			for (uint8_t k = 0; k < n; k++)
				for (uint16_t i = 0; i < 256; i++)
					tx((uint8_t)i);
		} else if (c == 'W') {
			wdt_enable(WDTO_60MS);
			cli();
			for (;;)
				;
		} else if (c == 'w') {
			wdt_enable(WDTO_60MS);
			feed = 1;
			tx('w');
		} else {
			tx(c);
		}
	}
}
