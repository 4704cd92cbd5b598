// hal.h for the host tests: a simulated clock, a UART line at 115200 baud, an EEPROM array
// with the AVR's write time, and the fake I2C bus.
#include "hal.h"
#include "host.h"
#include <string.h>

namespace host {
uint64_t t_ticks;
std::vector<uint8_t> out;
uint8_t eeprom[4096];
uint16_t adc_counts;
uint8_t reset_cause = 1;
uint32_t eeprom_writes;
uint8_t porta;
std::vector<std::pair<uint64_t, uint8_t>> porta_log;
static std::vector<uint8_t> rx, tx;
static double tx_credit;
static uint64_t eeprom_busy_until;
static const uint16_t TX_SIZE = 1023;

void advance_us(uint64_t us) {
    t_ticks += us * 2;
    tx_credit += us * 11.52e-3;  // 115200 baud, 10 bits a byte
    while (tx_credit >= 1.0 && !tx.empty()) {
        out.push_back(tx.front());
        tx.erase(tx.begin());
        tx_credit -= 1.0;
    }
    if (tx.empty() && tx_credit > 1.0) tx_credit = 1.0;
}

void rx_push(const uint8_t *d, size_t n) { rx.insert(rx.end(), d, d + n); }

void reset_all() {
    t_ticks = 0;
    out.clear();
    rx.clear();
    tx.clear();
    tx_credit = 0;
    memset(eeprom, 0xFF, sizeof(eeprom));
    adc_counts = 614;  // 12.0 V through the default 4:1 divider at 5 V
    reset_cause = 1;
    eeprom_writes = 0;
    eeprom_busy_until = 0;
    porta = 0;
    porta_log.clear();
    bus_reset();
}
}  // namespace host

namespace hal {
void init() {}
uint32_t ticks() { return (uint32_t)host::t_ticks; }
uint32_t micros() { return (uint32_t)(host::t_ticks / 2); }
uint32_t millis() { return (uint32_t)(host::t_ticks / 2000); }
void delay_ms(uint16_t ms) { host::advance_us(ms * 1000ull); }

uint16_t uart_read(uint8_t *buf, uint16_t max) {
    uint16_t n = 0;
    while (n < max && !host::rx.empty()) {
        buf[n++] = host::rx.front();
        host::rx.erase(host::rx.begin());
    }
    return n;
}
uint16_t uart_tx_free() { return (uint16_t)(host::TX_SIZE - host::tx.size()); }
uint16_t uart_tx_size() { return host::TX_SIZE; }
void uart_write(const uint8_t *buf, uint16_t n) {
    for (uint16_t i = 0; i < n && host::tx.size() < host::TX_SIZE; i++) host::tx.push_back(buf[i]);
}
uint16_t uart_rx_overruns() { return 0; }

bool i2c_write(uint8_t addr, const uint8_t *data, uint8_t n) { return host::bus_write(addr, data, n); }
bool i2c_read(uint8_t addr, uint8_t *out, uint8_t n) { return host::bus_read(addr, out, n); }
bool i2c_read_reg(uint8_t addr, uint8_t reg, uint8_t *out, uint8_t n) {
    return host::bus_write(addr, &reg, 1) && host::bus_read(addr, out, n);
}
uint16_t i2c_timeouts() { return 0; }

void relays_write(uint8_t v) {
    v &= 0x7F;
    if (v != host::porta) host::porta_log.push_back(std::make_pair(host::t_ticks, v));
    host::porta = v;
}
uint8_t relays_read() { return host::porta; }
void led(bool) {}

void adc_start(uint8_t) {}
bool adc_ready() { return true; }
uint16_t adc_value() { return host::adc_counts; }

uint8_t eeprom_read(uint16_t addr) { return host::eeprom[addr & 0xFFF]; }
bool eeprom_ready() { return host::t_ticks >= host::eeprom_busy_until; }
void eeprom_write(uint16_t addr, uint8_t v) {
    host::eeprom[addr & 0xFFF] = v;
    host::eeprom_writes++;
    host::eeprom_busy_until = host::t_ticks + 6800;  // 3.4 ms a byte (datasheet)
}

void idle() {}
void wdt_start() {}
void wdt_kick() {}
uint8_t reset_cause() { return host::reset_cause; }
uint16_t stack_free() { return 4000; }
}  // namespace hal
