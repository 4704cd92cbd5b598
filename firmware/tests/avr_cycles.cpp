// Cycle costs of the firmware's heavy pieces on the ATmega2560 itself (run under simavr by
// bench/bench_firmware_avr.py): Timer1 at clk/1 with its overflow counted, one line each
//   cycles NAME N
// on UART0. The same sources as the firmware; the signature check is the generated
// library's mavlink_signature_check on a signed MANUAL_CONTROL.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <math.h>
#include <stdio.h>

#include "ahrs.h"
#include "control.h"
#include "mav.h"
#include "params_table.h"
#include "relays.h"
#include "sensors.h"

mavlink_system_t mavlink_system = {1, 1};
void mav_send_bytes(mavlink_channel_t, const uint8_t *, uint16_t) {}
namespace hal {
bool i2c_write(uint8_t, const uint8_t *, uint8_t) { return false; }
bool i2c_read(uint8_t, uint8_t *, uint8_t) { return false; }
bool i2c_read_reg(uint8_t, uint8_t, uint8_t *, uint8_t) { return false; }
void delay_ms(uint16_t) {}
}  // namespace hal

static volatile uint16_t ovf;
ISR(TIMER1_OVF_vect) { ovf++; }
static uint32_t cycles() {
    cli();
    uint16_t lo = TCNT1, hi = ovf;
    if ((TIFR1 & (1 << TOV1)) && lo < 0x8000) hi++;
    sei();
    return (uint32_t)hi << 16 | lo;
}
static int uput(char c, FILE *) {
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = c;
    return 0;
}
static FILE out;
volatile float sink;

#define MEASURE(name, n, body)                                                          \
    do {                                                                                \
        uint32_t t0 = cycles();                                                         \
        for (uint16_t i = 0; i < (n); i++) { body; }                                    \
        uint32_t t1 = cycles();                                                         \
        printf("cycles %s %lu\n", name, (unsigned long)((t1 - t0) / (n)));              \
    } while (0)

int main() {
    UCSR0A = (1 << U2X0);
    UBRR0 = 16;
    UCSR0B = (1 << TXEN0);
    fdev_setup_stream(&out, uput, NULL, _FDEV_SETUP_WRITE);
    stdout = &out;
    TCCR1B = (1 << CS10);
    TIMSK1 = (1 << TOIE1);
    sei();

    Ahrs a;
    a.reset();
    a.tau_s = 0.5f;
    a.declination_rad = 0.27f;
    Vec3 f = {0.1f, -0.2f, -9.8f}, g = {0.01f, 0.02f, 0.3f}, m = {0.15f, 0.05f, -0.5f};
    a.update(0.02f, f, g, m, true);
    MEASURE("ahrs_update", 20, g.z += 0.001f; a.update(0.02f, f, g, m, true); sink = a.yaw);

    RelayBank b;
    b.reset();
    b.cfg.mode = RELAY_PROPORTIONAL;
    b.cfg.dwell_s = 0.05f;
    b.cfg.on_thr = 0.5f;
    b.cfg.off_thr = 0.25f;
    b.cfg.cycle_s = 0.2f;
    float d[3] = {0.3f, -0.6f, 0.1f};
    MEASURE("relay_bank_proportional", 50, b.command(i * 5u, d));
    b.cfg.mode = RELAY_SYNCHRONOUS;
    b.cfg.cycle_s = 1.2f;
    b.cfg.budget = RelayBudget{RELAY_BUDGET_ENABLED, RELAY_BUDGET_WEAR_PRIORITY, RELAY_BUDGET_EN_PER_S,
                               RELAY_BUDGET_REV_PER_S, RELAY_BUDGET_BUCKET_S};
    b.reset();
    MEASURE("relay_bank_command", 50, b.command(i * 5u, d));

    Contacts c;
    c.reset(0);
    int8_t lv[3] = {1, -1, 0};
    MEASURE("contacts_step", 50, lv[0] = (int8_t)(i & 1); c.step(i * 5000u, lv, false));

    Autopilot ap;
    ap.reset();
    AutopilotGains gains = {4, 0, 3, 0.02f, 0.08f, 4, 0, 0.6f, 0.015f, 0.04f, 0.1f, 1, 0.035f, 0.2f, 0.576f, 10.8f, 0.25f, 0};
    ap.set_gains(gains);
    Nav nav = {1.0f, 0.01f, 0.3f, 0.02f};
    Pilot p = {300, 0, 600, 0};
    float dem[3];
    MEASURE("alt_hold_law", 50, nav.depth_m += 0.001f; ap.update(MODE_ALT_HOLD, i * 5u, nav, p, dem); sink = dem[2]);

    uint16_t C[8] = {0, 34982, 36352, 20328, 22354, 26646, 26146, 0};
    int32_t pr, t;
    MEASURE("ms5837_compute", 20, ms5837_compute(C, 4958179u + i, 6815414u, &pr, &t); sink = pr);

    // A signed MANUAL_CONTROL, verified by the generated library (what a signed command costs).
    static mavlink_signing_t tx_sign, rx_sign;
    static mavlink_signing_streams_t streams;
    for (uint8_t i = 0; i < 32; i++) tx_sign.secret_key[i] = rx_sign.secret_key[i] = (uint8_t)(i * 7 + 1);
    tx_sign.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    tx_sign.timestamp = 1000;
    mavlink_get_channel_status(MAVLINK_COMM_0)->signing = &tx_sign;
    static mavlink_message_t msg;
    mavlink_msg_manual_control_pack(255, 190, &msg, 1, 500, 0, 600, -200, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0);
    // A packed message keeps its CRC after the payload; the parser would have put it in ck[].
    msg.ck[0] = (uint8_t)_MAV_PAYLOAD(&msg)[msg.len];
    msg.ck[1] = (uint8_t)_MAV_PAYLOAD(&msg)[msg.len + 1];
    MEASURE("signature_check", 3, rx_sign.timestamp = 0; streams.num_signing_streams = 0;
            sink = mavlink_signature_check(&rx_sign, &streams, &msg) ? 1.0f : 0.0f);
    printf("signature_ok %d\n", sink == 1.0f);
    printf("done\n");
    for (;;) {
    }
}
