/* The board's I2C bus at register level: MPU-9250 (with its AK8963 reached through the
 * MPU's bypass switch) and MS5837-30BA, as simavr TWI slaves.
 *
 * The truth they measure (body-frame specific force, rates, field; pressure; temperature)
 * comes from sensor_truth_t, set by the run loop from the control channel. Every value a
 * register returns is what the real part would return for that truth, in its raw units,
 * scales and byte orders, so the firmware's own drivers do the conversion. */
#ifndef SIMBOARD_SENSORS_H
#define SIMBOARD_SENSORS_H

#include <stdint.h>

#include <simavr/sim_avr.h>

typedef struct sensor_truth_t {
	double acc_m_s2[3];   /* specific force, body axes x fwd, y stbd, z down */
	double gyro_rad_s[3]; /* body rates */
	double mag_gauss[3];  /* field in body axes */
	double press_hPa;     /* absolute pressure at the depth sensor */
	double temp_degC;     /* water / board temperature */
} sensor_truth_t;

typedef struct sensor_stats_t {
	uint64_t transactions;   /* START conditions seen on the bus */
	uint64_t nacked;         /* addresses nobody answered */
	uint64_t imu_reads;      /* bytes read from the MPU-9250 */
	uint64_t mag_reads;      /* bytes read from the AK8963 */
	uint64_t baro_reads;     /* ADC results read from the MS5837 */
	uint64_t baro_early;     /* ADC reads before the conversion ended (returned 0) */
} sensor_stats_t;

typedef struct i2c_bus_t i2c_bus_t;

/* Attach the bus to the AVR's TWI. imu/baro: present on the bus at boot (1) or not (0). */
i2c_bus_t *i2c_bus_attach(avr_t *avr, const sensor_truth_t *truth, int imu_present, int baro_present);
void i2c_bus_set_present(i2c_bus_t *bus, int imu_present, int baro_present);
const sensor_stats_t *i2c_bus_stats(const i2c_bus_t *bus);
/* Power-on state of every part (the board's supply, not the AVR's watchdog, resets them). */
void i2c_bus_power_on(i2c_bus_t *bus);

/* MS5837-30BA maths, exposed for the self-test (simboard --selftest). */
void ms5837_prom(uint16_t prom[8]);
uint8_t ms5837_crc4(const uint16_t prom[8]);
/* Datasheet compensation: D1, D2 -> pressure [0.1 mbar], temperature [0.01 degC]. */
void ms5837_compensate(const uint16_t prom[8], uint32_t d1, uint32_t d2, int32_t *p_01mbar, int32_t *t_001C);
/* The raw D1, D2 the part converts for a truth (the inverse of the compensation). */
void ms5837_raw_for(const uint16_t prom[8], double press_hPa, double temp_degC, uint32_t *d1, uint32_t *d2);

#endif
