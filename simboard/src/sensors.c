/* Register-level I2C parts for simboard: MPU-9250, its AK8963 (bypass), MS5837-30BA.
 *
 * simavr's TWI master raises one message per bus event on TWI_IRQ_OUTPUT (START with the
 * 8-bit address byte, WRITE with a data byte, READ asking for a byte, STOP); a slave answers
 * an address or a written byte with an ACK message on TWI_IRQ_INPUT, and a read with a READ
 * message carrying the byte. An address nobody ACKs is a NACK to the firmware, which is how
 * an absent part looks (a board on a desk, a broken cable). Register maps and timings are
 * from the parts' datasheets; the values are those the parts return for the truth. */
#include "sensors.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/avr_twi.h>
#include <simavr/sim_io.h>
#include <simavr/sim_irq.h>

#define G0 9.80665
#define DEG_PER_RAD (180.0 / M_PI)

/* ---- helpers ------------------------------------------------------------------------- */

static uint64_t now_us(avr_t *avr) { return avr->cycle / (avr->frequency / 1000000u); }

static int16_t sat16(double v)
{
	if (v > 32767.0) return 32767;
	if (v < -32768.0) return -32768;
	return (int16_t)lrint(v);
}

static void chip_imu(const double body[3], double out[3]);

/* ---- MPU-9250 (accel, gyro, temperature) at 0x68 ------------------------------------- */

enum {
	MPU_ADDR = 0x68,
	MPU_SMPLRT_DIV = 0x19, MPU_CONFIG = 0x1A, MPU_GYRO_CONFIG = 0x1B, MPU_ACCEL_CONFIG = 0x1C,
	MPU_INT_PIN_CFG = 0x37, MPU_INT_STATUS = 0x3A, MPU_ACCEL_XOUT_H = 0x3B, MPU_TEMP_OUT_H = 0x41,
	MPU_GYRO_XOUT_H = 0x43, MPU_USER_CTRL = 0x6A, MPU_PWR_MGMT_1 = 0x6B, MPU_WHO_AM_I = 0x75,
	MPU_WHO = 0x71,
};

typedef struct mpu_t {
	uint8_t reg[128];
	uint8_t ptr;
	int first_write; /* the next written byte is the register pointer */
} mpu_t;

static void mpu_power_on(mpu_t *m)
{
	memset(m->reg, 0, sizeof m->reg);
	m->reg[MPU_PWR_MGMT_1] = 0x01; /* datasheet reset value: clock auto-select, awake */
	m->reg[MPU_WHO_AM_I] = MPU_WHO;
	m->ptr = 0;
}

/* Latch one coherent sample into the output registers (the part updates them all at once). */
static void mpu_latch(mpu_t *m, const sensor_truth_t *t)
{
	uint8_t *r = m->reg;
	if (r[MPU_PWR_MGMT_1] & 0x40) { /* SLEEP: the outputs hold zero */
		memset(&r[MPU_ACCEL_XOUT_H], 0, 14);
		return;
	}
	double lsb_per_g = 16384.0 / (double)(1 << ((r[MPU_ACCEL_CONFIG] >> 3) & 3));
	double lsb_per_dps = 131.0 / (double)(1 << ((r[MPU_GYRO_CONFIG] >> 3) & 3));
	int16_t v[7];
	double acc[3], gyro[3];
	chip_imu(t->acc_m_s2, acc);
	chip_imu(t->gyro_rad_s, gyro);
	for (int i = 0; i < 3; i++) {
		v[i] = sat16(acc[i] / G0 * lsb_per_g);
		v[4 + i] = sat16(gyro[i] * DEG_PER_RAD * lsb_per_dps);
	}
	v[3] = sat16((t->temp_degC - 21.0) * 333.87); /* TEMP_degC = TEMP_OUT / 333.87 + 21 */
	for (int i = 0; i < 7; i++) {
		r[MPU_ACCEL_XOUT_H + 2 * i] = (uint8_t)((uint16_t)v[i] >> 8);
		r[MPU_ACCEL_XOUT_H + 2 * i + 1] = (uint8_t)((uint16_t)v[i] & 0xFF);
	}
	r[MPU_INT_STATUS] |= 0x01; /* RAW_DATA_RDY */
}

static void mpu_write(mpu_t *m, uint8_t data)
{
	if (m->first_write) {
		m->ptr = data & 0x7F;
		m->first_write = 0;
		return;
	}
	uint8_t a = m->ptr;
	m->ptr = (m->ptr + 1) & 0x7F;
	if (a == MPU_WHO_AM_I || (a >= MPU_INT_STATUS && a <= 0x60))
		return; /* read-only */
	if (a == MPU_PWR_MGMT_1 && (data & 0x80)) { /* H_RESET: every register to its default */
		mpu_power_on(m);
		return;
	}
	m->reg[a] = data;
}

static uint8_t mpu_read(mpu_t *m)
{
	uint8_t a = m->ptr;
	m->ptr = (m->ptr + 1) & 0x7F;
	uint8_t v = m->reg[a];
	if (a == MPU_INT_STATUS)
		m->reg[a] = 0; /* cleared by reading */
	return v;
}

/* ---- AK8963 magnetometer at 0x0C, reachable only through the MPU's bypass ------------- */

enum {
	AK_ADDR = 0x0C,
	AK_WIA = 0x00, AK_INFO = 0x01, AK_ST1 = 0x02, AK_HXL = 0x03, AK_ST2 = 0x09, AK_CNTL1 = 0x0A,
	AK_CNTL2 = 0x0B, AK_ASAX = 0x10,
};
static const uint8_t AK_ASA[3] = {0xB0, 0xB3, 0xA5}; /* a part's fuse-ROM sensitivity trims */

typedef struct ak_t {
	uint8_t reg[0x13];
	uint8_t ptr;
	int first_write;
	uint64_t next_meas_us; /* continuous modes: the next measurement */
	uint64_t single_done_us; /* single mode: when the measurement ends (0: none running) */
} ak_t;

static void ak_power_on(ak_t *k)
{
	memset(k->reg, 0, sizeof k->reg);
	k->reg[AK_WIA] = 0x48;
	k->reg[AK_INFO] = 0x9A;
	k->ptr = 0;
	k->next_meas_us = 0;
	k->single_done_us = 0;
}

static void ak_measure(ak_t *k, const sensor_truth_t *t, const double chip_mag_gauss[3])
{
	(void)t;
	int bit16 = (k->reg[AK_CNTL1] >> 4) & 1;
	double ut_per_lsb = bit16 ? 0.15 : 0.6;
	int overflow = 0;
	for (int i = 0; i < 3; i++) {
		double adj = ((double)AK_ASA[i] - 128.0) * 0.5 / 128.0 + 1.0;
		double ut = chip_mag_gauss[i] * 100.0; /* 1 gauss = 100 uT */
		if (fabs(ut) > 4912.0)
			overflow = 1;
		int16_t raw = sat16(ut / ut_per_lsb / adj);
		int16_t lim = bit16 ? 32760 : 8190;
		if (raw > lim) raw = lim;
		if (raw < -lim) raw = -lim;
		k->reg[AK_HXL + 2 * i] = (uint8_t)((uint16_t)raw & 0xFF); /* little-endian */
		k->reg[AK_HXL + 2 * i + 1] = (uint8_t)((uint16_t)raw >> 8);
	}
	if (k->reg[AK_ST1] & 0x01)
		k->reg[AK_ST1] |= 0x02; /* DOR: the previous sample was never read */
	k->reg[AK_ST1] |= 0x01;     /* DRDY */
	k->reg[AK_ST2] = (uint8_t)((overflow ? 0x08 : 0) | (bit16 ? 0x10 : 0));
}

static void ak_update(ak_t *k, uint64_t t_us, const sensor_truth_t *t, const double chip_mag[3])
{
	uint8_t mode = k->reg[AK_CNTL1] & 0x0F;
	uint64_t period = mode == 0x02 ? 125000 : mode == 0x06 ? 10000 : 0;
	if (period) {
		if (k->next_meas_us == 0)
			k->next_meas_us = t_us + period;
		if (t_us >= k->next_meas_us) {
			ak_measure(k, t, chip_mag);
			k->next_meas_us += period * ((t_us - k->next_meas_us) / period + 1);
		}
	} else if (mode == 0x01 && k->single_done_us && t_us >= k->single_done_us) {
		ak_measure(k, t, chip_mag);
		k->single_done_us = 0;
		k->reg[AK_CNTL1] &= 0xF0; /* back to power-down after a single measurement */
	}
}

static void ak_write(ak_t *k, uint8_t data, uint64_t t_us)
{
	if (k->first_write) {
		k->ptr = data;
		k->first_write = 0;
		return;
	}
	uint8_t a = k->ptr++;
	if (a == AK_CNTL1) {
		k->reg[AK_CNTL1] = data & 0x1F;
		k->next_meas_us = 0;
		k->single_done_us = (data & 0x0F) == 0x01 ? t_us + 7200 : 0; /* 7.2 ms max */
	} else if (a == AK_CNTL2) {
		if (data & 0x01)
			ak_power_on(k); /* SRST */
	} else if (a == 0x0C || a == 0x0F) {
		k->reg[a] = data; /* ASTC, I2CDIS */
	}
}

static uint8_t ak_read(ak_t *k)
{
	uint8_t a = k->ptr++;
	if (a >= sizeof k->reg)
		return 0;
	if (a >= AK_ASAX && a <= AK_ASAX + 2)
		return (k->reg[AK_CNTL1] & 0x0F) == 0x0F ? AK_ASA[a - AK_ASAX] : 0; /* fuse ROM mode only */
	uint8_t v = k->reg[a];
	if (a == AK_ST2)
		k->reg[AK_ST1] &= (uint8_t)~0x03; /* reading ST2 ends the read: DRDY, DOR cleared */
	return v;
}

/* ---- MS5837-30BA pressure sensor at 0x76 ---------------------------------------------- */

enum { MS_ADDR = 0x76 };
/* Maximum conversion times per OSR 256..8192 [us] (datasheet). */
static const uint32_t MS_CONV_US[6] = {600, 1170, 2280, 4540, 9040, 18080};

typedef struct ms_t {
	uint16_t prom[8];
	uint8_t cmd;        /* last command */
	int prom_word;      /* PROM word being read (-1: none) */
	int conv_kind;      /* 1: D1 (pressure), 2: D2 (temperature), 0: none */
	uint64_t conv_done_us;
	uint32_t adc;       /* result being read out */
	int adc_valid;      /* a finished conversion not yet read */
	int out_index;      /* bytes read in this transaction */
	uint32_t out_value;
	int out_len;
} ms_t;

void ms5837_prom(uint16_t prom[8])
{
	/* The datasheet's example coefficients for the 30BA, with the CRC-4 in word 0. */
	static const uint16_t c[7] = {0x0000, 34982, 36352, 20328, 22354, 26646, 26146};
	memcpy(prom, c, sizeof c);
	prom[7] = 0;
	prom[0] = (uint16_t)(0x0A1C & 0x0FFF); /* factory data bits */
	prom[0] |= (uint16_t)(ms5837_crc4(prom) << 12);
}

uint8_t ms5837_crc4(const uint16_t prom_in[8])
{
	/* CRC-4 over the seven PROM words (word 0 without its CRC nibble, word 7 as zero), as
	 * the datasheet defines it: polynomial 0x3 in the top nibble of a 16-bit remainder. */
	uint16_t prom[8];
	memcpy(prom, prom_in, sizeof prom);
	prom[0] &= 0x0FFF;
	prom[7] = 0;
	uint16_t rem = 0;
	for (int i = 0; i < 16; i++) {
		rem ^= (i & 1) ? (uint16_t)(prom[i >> 1] & 0x00FF) : (uint16_t)(prom[i >> 1] >> 8);
		for (int b = 0; b < 8; b++)
			rem = (rem & 0x8000) ? (uint16_t)((rem << 1) ^ 0x3000) : (uint16_t)(rem << 1);
	}
	return (uint8_t)((rem >> 12) & 0x0F);
}

void ms5837_compensate(const uint16_t C[8], uint32_t d1, uint32_t d2, int32_t *p_01mbar, int32_t *t_001C)
{
	int64_t dT = (int64_t)d2 - (int64_t)C[5] * 256;
	int64_t temp = 2000 + dT * C[6] / 8388608LL;
	int64_t off = (int64_t)C[2] * 65536 + (int64_t)C[4] * dT / 128;
	int64_t sens = (int64_t)C[1] * 32768 + (int64_t)C[3] * dT / 256;
	int64_t ti, offi, sensi;
	if (temp < 2000) {
		ti = 3 * dT * dT / 8589934592LL;
		offi = 3 * (temp - 2000) * (temp - 2000) / 2;
		sensi = 5 * (temp - 2000) * (temp - 2000) / 8;
		if (temp < -1500) {
			offi += 7 * (temp + 1500) * (temp + 1500);
			sensi += 4 * (temp + 1500) * (temp + 1500);
		}
	} else {
		ti = 2 * dT * dT / 137438953472LL;
		offi = (temp - 2000) * (temp - 2000) / 16;
		sensi = 0;
	}
	int64_t off2 = off - offi, sens2 = sens - sensi;
	*t_001C = (int32_t)(temp - ti);
	*p_01mbar = (int32_t)((((int64_t)d1 * sens2) / 2097152 - off2) / 8192);
}

void ms5837_raw_for(const uint16_t C[8], double press_hPa, double temp_degC, uint32_t *d1_out, uint32_t *d2_out)
{
	const int64_t DMAX = (1 << 24) - 1;
	int32_t want_t = (int32_t)lrint(temp_degC * 100.0);
	int32_t want_p = (int32_t)lrint(press_hPa * 10.0);
	int32_t p, t;
	/* D2 from the first-order law, refined against the full compensation (monotonic in D2). */
	int64_t d2 = (int64_t)C[5] * 256 + (int64_t)(want_t - 2000) * 8388608LL / C[6];
	for (int k = 0; k < 4; k++) {
		if (d2 < 0) d2 = 0;
		if (d2 > DMAX) d2 = DMAX;
		ms5837_compensate(C, 0, (uint32_t)d2, &p, &t);
		if (t == want_t)
			break;
		d2 += (int64_t)(want_t - t) * 8388608LL / C[6] + (want_t > t ? 1 : -1);
	}
	if (d2 < 0) d2 = 0;
	if (d2 > DMAX) d2 = DMAX;
	/* D1: P is linear in D1 for a fixed D2; solve, then step to the nearest match. */
	int32_t p0, p1;
	ms5837_compensate(C, 0, (uint32_t)d2, &p0, &t);
	ms5837_compensate(C, 1 << 23, (uint32_t)d2, &p1, &t);
	double slope = (double)(p1 - p0) / (double)(1 << 23);
	int64_t d1 = slope > 0 ? (int64_t)llround((want_p - p0) / slope) : 0;
	for (int k = 0; k < 64; k++) {
		if (d1 < 0) d1 = 0;
		if (d1 > DMAX) d1 = DMAX;
		ms5837_compensate(C, (uint32_t)d1, (uint32_t)d2, &p, &t);
		if (p == want_p || d1 == 0 || d1 == DMAX)
			break;
		d1 += p < want_p ? 1 : -1;
	}
	*d1_out = (uint32_t)d1;
	*d2_out = (uint32_t)d2;
}

static void ms_power_on(ms_t *s)
{
	memset(s, 0, sizeof *s);
	ms5837_prom(s->prom);
	s->prom_word = -1;
}

static void ms_command(ms_t *s, uint8_t cmd, uint64_t t_us)
{
	s->cmd = cmd;
	s->out_index = 0;
	s->out_len = 0;
	if (cmd == 0x1E) { /* RESET: PROM reloaded, conversion abandoned */
		ms_power_on(s);
		return;
	}
	if ((cmd & 0xF0) == 0x40 || (cmd & 0xF0) == 0x50) {
		int osr = (cmd & 0x0F) >> 1;
		if (osr > 5 || (cmd & 1))
			return; /* not a command of the part: ignored */
		s->conv_kind = (cmd & 0xF0) == 0x40 ? 1 : 2;
		s->conv_done_us = t_us + MS_CONV_US[osr];
		s->adc_valid = 0;
		return;
	}
	if (cmd == 0x00) { /* ADC read: 24 bits, 0 when no finished conversion waits */
		s->out_len = 3;
		s->out_value = 0;
		return;
	}
	if (cmd >= 0xA0 && cmd <= 0xAE && !(cmd & 1)) {
		s->out_len = 2;
		s->out_value = s->prom[(cmd - 0xA0) >> 1];
	}
}

/* ---- the bus --------------------------------------------------------------------------- */

enum { DEV_NONE = 0, DEV_MPU, DEV_AK, DEV_MS };

struct i2c_bus_t {
	avr_t *avr;
	avr_irq_t *irq;
	const sensor_truth_t *truth;
	int imu_present, baro_present;
	int selected;  /* device addressed by the current transaction */
	int reading;   /* R/W bit of the current transaction */
	int sla_w_pending; /* an SLA+W just went out: its status comes next */
	mpu_t mpu;
	ak_t ak;
	ms_t ms;
	sensor_stats_t stats;
};

/* Body axes (x forward, y starboard, z down) to the parts' axes. The board carries the
 * MPU-9250 component side up with its x forward (firmware/INTERFACE.md, Axes):
 * mpu = (bx, -by, -bz). The AK8963 die sits in the same package with X and Y swapped and
 * Z reversed against the MPU's (MPU-9250 datasheet, orientation of axes):
 * ak = (mpu_y, mpu_x, -mpu_z) = (-by, bx, bz). */
static void chip_imu(const double body[3], double out[3])
{
	out[0] = body[0];
	out[1] = -body[1];
	out[2] = -body[2];
}

static void chip_mag(const sensor_truth_t *t, double out[3])
{
	out[0] = -t->mag_gauss[1];
	out[1] = t->mag_gauss[0];
	out[2] = t->mag_gauss[2];
}

static int bus_device(i2c_bus_t *b, uint8_t addr7)
{
	if (addr7 == MPU_ADDR && b->imu_present)
		return DEV_MPU;
	/* The AK8963 hangs off the MPU's auxiliary bus; the host sees it only through the
	 * bypass switch (INT_PIN_CFG.BYPASS_EN) with the MPU's own I2C master off. */
	if (addr7 == AK_ADDR && b->imu_present && (b->mpu.reg[MPU_INT_PIN_CFG] & 0x02)
	    && !(b->mpu.reg[MPU_USER_CTRL] & 0x20))
		return DEV_AK;
	if (addr7 == MS_ADDR && b->baro_present)
		return DEV_MS;
	return DEV_NONE;
}

static void bus_ack(i2c_bus_t *b, uint8_t addr)
{
	avr_raise_irq(b->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, addr, 1));
}

static uint8_t bus_read_byte(i2c_bus_t *b)
{
	uint64_t t = now_us(b->avr);
	double m[3];
	switch (b->selected) {
	case DEV_MPU:
		b->stats.imu_reads++;
		return mpu_read(&b->mpu);
	case DEV_AK:
		b->stats.mag_reads++;
		chip_mag(b->truth, m);
		ak_update(&b->ak, t, b->truth, m);
		return ak_read(&b->ak);
	case DEV_MS: {
		ms_t *s = &b->ms;
		if (s->out_index == 0 && s->cmd == 0x00 && s->out_len == 3) {
			if (s->conv_kind && t >= s->conv_done_us && !s->adc_valid) {
				uint32_t d1, d2;
				ms5837_raw_for(s->prom, b->truth->press_hPa, b->truth->temp_degC, &d1, &d2);
				s->out_value = s->conv_kind == 1 ? d1 : d2;
				s->conv_kind = 0;
				b->stats.baro_reads++;
			} else {
				s->out_value = 0; /* read during or without a conversion */
				b->stats.baro_early++;
			}
		}
		if (s->out_index >= s->out_len)
			return 0;
		int shift = 8 * (s->out_len - 1 - s->out_index++);
		return (uint8_t)(s->out_value >> shift);
	}
	}
	return 0xFF;
}

static void bus_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	i2c_bus_t *b = (i2c_bus_t *)param;
	avr_twi_msg_irq_t v;
	v.u.v = value;
	uint8_t msg = v.u.twi.msg;
	if (getenv("SIMBOARD_TWI_TRACE"))
		fprintf(stderr, "twi %llu msg %02x addr %02x data %02x\n", (unsigned long long)now_us(b->avr), msg, v.u.twi.addr, v.u.twi.data);
	if (msg & TWI_COND_STOP)
		b->selected = DEV_NONE;
	if (msg & TWI_COND_START) {
		b->stats.transactions++;
		uint8_t addr = v.u.twi.addr;
		b->selected = bus_device(b, addr >> 1);
		b->reading = addr & 1;
		b->sla_w_pending = !b->reading;
		if (b->selected == DEV_NONE) {
			b->stats.nacked++;
			return; /* nobody pulls SDA low: NACK */
		}
		bus_ack(b, addr);
		if (b->selected == DEV_MPU) {
			b->mpu.first_write = !b->reading;
			if (b->reading)
				mpu_latch(&b->mpu, b->truth); /* a burst read sees one sample */
		} else if (b->selected == DEV_AK) {
			b->ak.first_write = !b->reading;
		} else if (b->selected == DEV_MS) {
			b->ms.out_index = 0;
		}
		return;
	}
	if (b->selected == DEV_NONE)
		return;
	if (msg & TWI_COND_WRITE) {
		bus_ack(b, v.u.twi.addr);
		uint64_t t = now_us(b->avr);
		if (b->selected == DEV_MPU)
			mpu_write(&b->mpu, v.u.twi.data);
		else if (b->selected == DEV_AK)
			ak_write(&b->ak, v.u.twi.data, t);
		else if (b->selected == DEV_MS)
			ms_command(&b->ms, v.u.twi.data, t);
	}
	if (msg & TWI_COND_READ) {
		uint8_t data = bus_read_byte(b);
		avr_raise_irq(b->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, v.u.twi.addr, data));
	}
}

/* simavr 1.6 reports SLA+W as a data byte (TWSR 0x28/0x30 instead of the chip's
 * 0x18/0x20), because the address was written through TWDR; a driver that checks for
 * MT_SLA_ACK, as the datasheet's example does, would give up. The status of the address
 * phase is put right here, as upstream simavr did after 1.6. */
static void status_fix(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	i2c_bus_t *b = param;
	if (!b->sla_w_pending)
		return;
	b->sla_w_pending = 0;
	uint8_t fixed = value == 0x28 ? 0x18 : value == 0x30 ? 0x20 : 0;
	if (fixed) {
		uint8_t *twsr = &b->avr->data[0xB9];
		*twsr = (uint8_t)((*twsr & 0x07) | fixed);
	}
}

static const char *bus_irq_names[2] = {
	[TWI_IRQ_INPUT] = "8>sensors.out",
	[TWI_IRQ_OUTPUT] = "32<sensors.in",
};

void i2c_bus_power_on(i2c_bus_t *b)
{
	mpu_power_on(&b->mpu);
	ak_power_on(&b->ak);
	ms_power_on(&b->ms);
	b->selected = DEV_NONE;
}

i2c_bus_t *i2c_bus_attach(avr_t *avr, const sensor_truth_t *truth, int imu_present, int baro_present)
{
	i2c_bus_t *b = calloc(1, sizeof *b);
	if (!b)
		return NULL;
	b->avr = avr;
	b->truth = truth;
	b->imu_present = imu_present;
	b->baro_present = baro_present;
	i2c_bus_power_on(b);
	b->irq = avr_alloc_irq(&avr->irq_pool, 0, 2, bus_irq_names);
	avr_irq_register_notify(b->irq + TWI_IRQ_OUTPUT, bus_hook, b);
	avr_irq_t *twi_in = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT);
	avr_irq_t *twi_out = avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT);
	if (!twi_in || !twi_out) {
		free(b);
		return NULL;
	}
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS), status_fix, b);
	avr_connect_irq(b->irq + TWI_IRQ_INPUT, twi_in);
	avr_connect_irq(twi_out, b->irq + TWI_IRQ_OUTPUT);
	return b;
}

void i2c_bus_set_present(i2c_bus_t *b, int imu_present, int baro_present)
{
	/* A part plugged in (a cable fixed) comes up from its power-on state. */
	if (imu_present && !b->imu_present) {
		mpu_power_on(&b->mpu);
		ak_power_on(&b->ak);
	}
	if (baro_present && !b->baro_present)
		ms_power_on(&b->ms);
	b->imu_present = imu_present;
	b->baro_present = baro_present;
}

const sensor_stats_t *i2c_bus_stats(const i2c_bus_t *b) { return &b->stats; }
