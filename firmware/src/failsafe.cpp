#include "failsafe.h"
#include "pgm.h"
#include "text.h"

static FsEvent ev(uint8_t kind) {
    FsEvent e;
    e.kind = kind;
    e.disarm = e.neutral = e.was_armed = false;
    e.age_s = 0.0f;
    return e;
}

uint8_t Failsafes::gcs_heartbeat(uint32_t now_ms, FsEvent *out) {
    last_gcs_ms = now_ms;
    gcs_heard = true;
    if (gcs_active) {
        gcs_active = false;
        out[0] = ev(FS_GCS_CLEAR);
        return 1;
    }
    return 0;
}

uint8_t Failsafes::pilot_input(uint32_t now_ms, FsEvent *out) {
    last_pilot_ms = now_ms;
    pilot_heard = true;
    if (pilot_active) {
        pilot_active = false;
        out[0] = ev(FS_PILOT_CLEAR);
        return 1;
    }
    return 0;
}

void Failsafes::armed(uint32_t now_ms) {
    // Arming restarts the timers: the pilot gets a full timeout to start sending input.
    last_pilot_ms = now_ms;
    pilot_heard = true;
    if (!gcs_heard) {
        last_gcs_ms = now_ms;
        gcs_heard = true;
    }
}

uint8_t Failsafes::check(uint32_t now_ms, bool is_armed, bool manual, const FsConfig &cfg, FsEvent *out) {
    uint8_t n = 0;
    if (cfg.gcs_enabled && !gcs_active && gcs_heard) {
        float age = (now_ms - last_gcs_ms) * 0.001f;
        if (age >= cfg.gcs_timeout_s) {
            gcs_active = true;
            FsEvent e = ev(FS_GCS);
            e.age_s = age;
            e.was_armed = is_armed;
            e.disarm = is_armed;
            out[n++] = e;
        }
    }
    if (cfg.pilot_enabled && is_armed && manual && !pilot_active && pilot_heard) {
        float age = (now_ms - last_pilot_ms) * 0.001f;
        if (age >= cfg.pilot_timeout_s) {
            pilot_active = true;
            FsEvent e = ev(FS_PILOT);
            e.age_s = age;
            e.disarm = e.neutral = true;
            out[n++] = e;
        }
    }
    return n;
}

void fs_event_text(const FsEvent &e, char *buf, uint8_t n) {
    switch (e.kind) {
    case FS_GCS:
        if (e.was_armed) text_format(buf, n, FSTR("GCS failsafe: no heartbeat for %.1f s: disarmed"), (double)e.age_s);
        else text_format(buf, n, FSTR("GCS failsafe: no heartbeat for %.1f s: was disarmed"), (double)e.age_s);
        break;
    case FS_PILOT:
        text_format(buf, n, FSTR("Pilot failsafe: no input %.1f s: neutral, disarmed"), (double)e.age_s);
        break;
    case FS_GCS_CLEAR:
        text_format(buf, n, FSTR("GCS heartbeat back: GCS failsafe cleared"));
        break;
    case FS_PILOT_CLEAR:
        text_format(buf, n, FSTR("Pilot input back: pilot failsafe cleared"));
        break;
    default:
        buf[0] = 0;
    }
}
