// The two failsafes of rov_hil/firmware_sim/failsafe.py, on the board's millisecond clock.
#pragma once
#include <stdint.h>

enum FsEventKind { FS_NONE = 0, FS_GCS, FS_PILOT, FS_GCS_CLEAR, FS_PILOT_CLEAR };

struct FsEvent {
    uint8_t kind;
    bool disarm, neutral;
    float age_s;       // FS_GCS / FS_PILOT: how long without input
    bool was_armed;    // FS_GCS: "disarmed" or "was disarmed"
};

struct FsConfig {
    bool gcs_enabled;
    float gcs_timeout_s;
    bool pilot_enabled;
    float pilot_timeout_s;
};

class Failsafes {
public:
    bool gcs_heard, pilot_heard;
    uint32_t last_gcs_ms, last_pilot_ms;
    bool gcs_active, pilot_active;

    void reset() { gcs_heard = pilot_heard = gcs_active = pilot_active = false; }
    bool active() const { return gcs_active || pilot_active; }
    // Each returns the number of events written to out (at most 2).
    uint8_t gcs_heartbeat(uint32_t now_ms, FsEvent *out);
    uint8_t pilot_input(uint32_t now_ms, FsEvent *out);
    void armed(uint32_t now_ms);
    uint8_t check(uint32_t now_ms, bool armed, bool manual, const FsConfig &cfg, FsEvent *out);
};

// The STATUSTEXT of an event (firmware_sim's words), into buf (>= 51 bytes).
void fs_event_text(const FsEvent &ev, char *buf, uint8_t n);
