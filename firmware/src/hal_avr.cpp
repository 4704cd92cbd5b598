// hal.h on the ATmega2560's registers (datasheet sections in the comments).
#include "hal.h"

#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/atomic.h>

// MCUSR as it was at reset; .noinit so the C runtime's bss clearing leaves it alone.
static uint8_t mcusr_at_reset __attribute__((section(".noinit")));

extern uint8_t _end;        // end of .bss/.noinit: the stack may grow down to here
extern uint8_t __stack;     // RAMEND
static const uint8_t PAINT = 0xC5;

// The first code after reset, before .data/.bss are set up: relays low and outputs,
// the watchdog stopped (after a watchdog reset it stays on at 16 ms, WDRF must be cleared
// first), and the free RAM painted for the stack's high-water mark.
extern "C" void early_init(void) __attribute__((naked, used, section(".init3")));
extern "C" void early_init(void) {
    PORTA = 0x00;
    DDRA = 0x7F;
    mcusr_at_reset = MCUSR;
    MCUSR = 0;
    wdt_disable();
    // Paint from the end of the static data to just below the current stack pointer
    // (nothing is on the stack yet in .init3).
    uint8_t *p = &_end;
    uint8_t *sp = (uint8_t *)SP;
    while (p < sp - 2) *p++ = PAINT;
}

namespace {
volatile uint16_t t1_high;

enum { RX_SIZE = 512, TX_SIZE = 1024 };
volatile uint8_t rx_buf[RX_SIZE];
volatile uint16_t rx_head, rx_tail;  // head written by the ISR
volatile uint16_t rx_overruns;
volatile uint8_t tx_buf[TX_SIZE];
volatile uint16_t tx_head, tx_tail;  // tail read by the ISR
uint16_t twi_timeouts;
}  // namespace

ISR(TIMER1_OVF_vect) { t1_high++; }

// Timer2 compare match at 1 kHz: it only wakes the CPU from idle sleep, so no task waits
// more than a millisecond past its due time.
EMPTY_INTERRUPT(TIMER2_COMPA_vect);

ISR(USART0_RX_vect) {
    uint8_t status = UCSR0A;
    uint8_t c = UDR0;
    if (status & (1 << DOR0)) rx_overruns++;
    if (status & (1 << FE0)) return;  // framing error: not a byte
    uint16_t next = (uint16_t)((rx_head + 1) % RX_SIZE);
    if (next == rx_tail) {
        rx_overruns++;
        return;
    }
    rx_buf[rx_head] = c;
    rx_head = next;
}

ISR(USART0_UDRE_vect) {
    if (tx_tail == tx_head) {
        UCSR0B &= (uint8_t)~(1 << UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (uint16_t)((tx_tail + 1) % TX_SIZE);
}

namespace hal {

void init() {
    // Timer1: normal mode, clk/8 = 2 MHz, overflow interrupt extends it to 32 bits.
    TCCR1A = 0;
    TCCR1B = (1 << CS11);
    TIMSK1 = (1 << TOIE1);
    // Timer2: CTC, clk/64, OCR2A 249: 1 kHz wake-up.
    TCCR2A = (1 << WGM21);
    TCCR2B = (1 << CS22);
    OCR2A = 249;
    TIMSK2 = (1 << OCIE2A);
    set_sleep_mode(SLEEP_MODE_IDLE);
    // UART0: 115200 8N1 with U2X (UBRR 16: 117647 baud, +2.1 %).
    UCSR0A = (1 << U2X0);
    UBRR0 = 16;
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
    // TWI at 400 kHz: SCL = F_CPU / (16 + 2 TWBR 4^TWPS).
    TWSR = 0;
    TWBR = 12;
    TWCR = (1 << TWEN);
    // LED D13 = PB7.
    DDRB |= (1 << PB7);
    // ADC: AVcc reference, prescaler 128 (125 kHz).
    ADMUX = (1 << REFS0);
    ADCSRA = (1 << ADEN) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
    DIDR0 = 0x01;  // A0 digital input off
    sei();
}

uint32_t ticks() {
    uint16_t hi, lo;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        hi = t1_high;
        lo = TCNT1;
        // An overflow pending while interrupts were off: count it.
        if ((TIFR1 & (1 << TOV1)) && lo < 0x8000) hi++;
    }
    return (uint32_t)hi << 16 | lo;
}

uint32_t micros() { return ticks() >> 1; }
uint32_t millis() { return ticks() / 2000u; }

void delay_ms(uint16_t ms) {
    uint32_t t0 = ticks();
    while (ticks() - t0 < (uint32_t)ms * 2000u) wdt_reset();
}

uint16_t uart_read(uint8_t *buf, uint16_t max) {
    uint16_t n = 0;
    while (n < max && rx_tail != rx_head) {
        buf[n++] = rx_buf[rx_tail];
        rx_tail = (uint16_t)((rx_tail + 1) % RX_SIZE);
    }
    return n;
}

uint16_t uart_tx_free() {
    uint16_t h, t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        h = tx_head;
        t = tx_tail;
    }
    return (uint16_t)(TX_SIZE - 1 - (uint16_t)((h + TX_SIZE - t) % TX_SIZE));
}

uint16_t uart_tx_size() { return TX_SIZE - 1; }

void uart_write(const uint8_t *buf, uint16_t n) {
    for (uint16_t i = 0; i < n; i++) {
        uint16_t next = (uint16_t)((tx_head + 1) % TX_SIZE);
        if (next == tx_tail) break;  // callers checked the room; never wait here
        tx_buf[tx_head] = buf[i];
        tx_head = next;
    }
    UCSR0B |= (1 << UDRIE0);
}

uint16_t uart_rx_overruns() { return rx_overruns; }

// --- TWI (datasheet 26: polled master) ---
static bool twi_wait() {
    uint32_t t0 = ticks();
    while (!(TWCR & (1 << TWINT))) {
        if (ticks() - t0 > 2000u) {  // 1 ms: a byte at 400 kHz takes 23 us
            twi_timeouts++;
            TWCR = 0;  // release the bus, reset the TWI
            TWCR = (1 << TWEN);
            return false;
        }
    }
    return true;
}

static uint8_t twi_status() { return TWSR & 0xF8; }

static bool twi_start(uint8_t sla) {
    TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWEN);
    if (!twi_wait()) return false;
    uint8_t st = twi_status();
    if (st != 0x08 && st != 0x10) return false;  // START / repeated START
    TWDR = sla;
    TWCR = (1 << TWINT) | (1 << TWEN);
    if (!twi_wait()) return false;
    st = twi_status();
    return st == 0x18 || st == 0x40;  // SLA+W ACK / SLA+R ACK
}

static void twi_stop() {
    TWCR = (1 << TWINT) | (1 << TWSTO) | (1 << TWEN);
    uint32_t t0 = ticks();
    while ((TWCR & (1 << TWSTO)) && ticks() - t0 < 2000u) {
    }
}

static bool twi_send(const uint8_t *d, uint8_t n) {
    for (uint8_t i = 0; i < n; i++) {
        TWDR = d[i];
        TWCR = (1 << TWINT) | (1 << TWEN);
        if (!twi_wait() || twi_status() != 0x28) return false;
    }
    return true;
}

static bool twi_recv(uint8_t *out, uint8_t n) {
    for (uint8_t i = 0; i < n; i++) {
        bool last = i + 1 == n;
        TWCR = (uint8_t)((1 << TWINT) | (1 << TWEN) | (last ? 0 : (1 << TWEA)));
        if (!twi_wait()) return false;
        if (twi_status() != (last ? 0x58 : 0x50)) return false;
        out[i] = TWDR;
    }
    return true;
}

bool i2c_write(uint8_t addr, const uint8_t *data, uint8_t n) {
    bool ok = twi_start((uint8_t)(addr << 1)) && twi_send(data, n);
    twi_stop();
    return ok;
}

bool i2c_read(uint8_t addr, uint8_t *out, uint8_t n) {
    bool ok = twi_start((uint8_t)(addr << 1 | 1)) && twi_recv(out, n);
    twi_stop();
    return ok;
}

bool i2c_read_reg(uint8_t addr, uint8_t reg, uint8_t *out, uint8_t n) {
    bool ok = twi_start((uint8_t)(addr << 1)) && twi_send(&reg, 1) && twi_start((uint8_t)(addr << 1 | 1)) &&
              twi_recv(out, n);
    twi_stop();
    return ok;
}

uint16_t i2c_timeouts() { return twi_timeouts; }

void relays_write(uint8_t porta) { PORTA = (uint8_t)(porta & 0x7F); }
uint8_t relays_read() { return PORTA; }
void led(bool on) {
    if (on) PORTB |= (1 << PB7);
    else PORTB &= (uint8_t)~(1 << PB7);
}

void adc_start(uint8_t channel) {
    ADMUX = (uint8_t)((1 << REFS0) | (channel & 0x07));
    ADCSRB &= (uint8_t)~(1 << MUX5);
    ADCSRA |= (1 << ADSC);
}
bool adc_ready() { return !(ADCSRA & (1 << ADSC)); }
uint16_t adc_value() { return ADC; }

uint8_t eeprom_read(uint16_t addr) { return eeprom_read_byte((const uint8_t *)addr); }
bool eeprom_ready() { return eeprom_is_ready(); }
void eeprom_write(uint16_t addr, uint8_t v) {
    // Datasheet 9.3.6: address and data, then EEMPE and EEPE within four cycles.
    EEAR = addr;
    EEDR = v;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        EECR = (1 << EEMPE);
        EECR |= (1 << EEPE);
    }
}

void idle() {
    // Idle sleep keeps the timers, the UART and the TWI running; any interrupt (the 1 kHz
    // tick, a received byte, the transmitter wanting its next byte) ends it. sleep_cpu()
    // right after sei() runs before any pending interrupt, so none is slept through.
    cli();
    sleep_enable();
    sei();
    sleep_cpu();
    sleep_disable();
}

void wdt_start() { wdt_enable(WDTO_250MS); }
void wdt_kick() { wdt_reset(); }
uint8_t reset_cause() { return mcusr_at_reset; }

uint16_t stack_free() {
    const uint8_t *p = &_end;
    uint16_t n = 0;
    while (p < (const uint8_t *)RAMEND && *p == PAINT) {
        p++;
        n++;
    }
    return n;
}

}  // namespace hal
