// Controls of the host HAL and the fake I2C bus, for the tests. The firmware's logic runs
// unchanged on top: only hal.h is replaced.
#pragma once
#include <stdint.h>
#include <stddef.h>
#include <utility>
#include <vector>

namespace host {
extern uint64_t t_ticks;             // 0.5 us since boot
void advance_us(uint64_t us);        // the clock moves; the TX ring drains at 115200 baud
void rx_push(const uint8_t *data, size_t n);
extern std::vector<uint8_t> out;     // bytes that left on the line
extern uint8_t eeprom[4096];
extern uint16_t adc_counts;
extern uint8_t reset_cause;
extern uint32_t eeprom_writes;
extern uint8_t porta;
extern std::vector<std::pair<uint64_t, uint8_t>> porta_log;  // (tick, value) at each change
void reset_all();                    // everything as at power-on with erased EEPROM

// Fake bus: which devices answer, and the body-frame truth they measure.
extern bool mpu_on, ms_on;
extern float roll, pitch, yaw;       // vehicle attitude [rad]
extern float rates[3];               // body rates [rad/s]
extern float press_mbar_unused;
extern uint32_t ms_d1, ms_d2;        // what the MS5837's ADC returns for D1 and D2
extern uint16_t ms_prom[8];
bool bus_write(uint8_t addr, const uint8_t *d, uint8_t n);
bool bus_read(uint8_t addr, uint8_t *out, uint8_t n);
void bus_reset();
}  // namespace host
