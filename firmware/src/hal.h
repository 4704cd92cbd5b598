// The thin hardware interface. hal_avr.cpp writes the ATmega2560's registers; the host
// tests link tests/hal_host.cpp instead, so every piece of logic above runs on both.
// No call here blocks for longer than its stated bound.
#pragma once
#include <stdint.h>

namespace hal {

void init();  // clock, UART0, TWI, ADC, LED; relays are already low (init3)

// --- clock (Timer1, 0.5 us ticks extended to 32 bits) ---
uint32_t ticks();   // 0.5 us units, wraps after 35 minutes (use differences)
uint32_t micros();
uint32_t millis();
void delay_ms(uint16_t ms);  // boot only; kicks the watchdog while it waits

// --- UART0 ---
uint16_t uart_read(uint8_t *buf, uint16_t max);  // what the RX ring holds, at most max
uint16_t uart_tx_free();                          // room in the TX ring [bytes]
uint16_t uart_tx_size();
void uart_write(const uint8_t *buf, uint16_t n);  // callers check uart_tx_free first
uint16_t uart_rx_overruns();                      // bytes lost (ring full or DOR0)

// --- I2C (TWI master) every wait bounded; false on NACK or timeout ---
bool i2c_write(uint8_t addr, const uint8_t *data, uint8_t n);
bool i2c_read(uint8_t addr, uint8_t *out, uint8_t n);
bool i2c_read_reg(uint8_t addr, uint8_t reg, uint8_t *out, uint8_t n);  // write reg, repeated start, read
uint16_t i2c_timeouts();

// --- GPIO ---
void relays_write(uint8_t porta);  // PORTA: PA0..PA6 (see INTERFACE.md)
uint8_t relays_read();
void led(bool on);

// --- ADC ---
void adc_start(uint8_t channel);
bool adc_ready();
uint16_t adc_value();

// --- EEPROM (4 KB) ---
uint8_t eeprom_read(uint16_t addr);
bool eeprom_ready();                       // no write in progress
void eeprom_write(uint16_t addr, uint8_t v);  // starts one byte write; only when ready

// --- idle ---
void idle();  // nothing to do this pass: sleep until the next interrupt (1 ms tick at most)

// --- watchdog and reset ---
void wdt_start();  // 250 ms, system reset
void wdt_kick();
uint8_t reset_cause();  // MCUSR as read at reset: 1 PORF, 2 EXTRF, 4 BORF, 8 WDRF

// --- stack ---
uint16_t stack_free();  // painted bytes never overwritten since boot

}  // namespace hal
