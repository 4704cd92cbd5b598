// The firmware's relay logic as a filter, so the Python tests can hold it against the
// model's (rov_hil/model/relays.py) on the same demands:
//   line 1:  MODE DWELL_S ON_THR OFF_THR CYCLE_S BUDGET   (MODE 0 proportional, 1 threshold,
//            2 synchronous; BUDGET 1: the packaged vehicle's switching budget, priority wear;
//            an optional 7th field VERTICAL 1: the vertical channel its own sigma-delta, as
//            rov_hil.model.simulator.vertical_relays gives the vertical thruster; both from
//            the packaged vehicle file, as the firmware has them: params_table.h)
//   then:    T_MS D0 D1 D2    -> prints L0 L1 L2     (RelayBank::command)
//            T_MS off         -> prints L0 L1 L2     (RelayBank::force_off)
#include <stdio.h>
#include <string.h>
#include "params_table.h"
#include "relays.h"

int main() {
    RelayBank b;
    unsigned mode, budget;
    if (scanf("%u %f %f %f %f %u", &mode, &b.cfg.dwell_s, &b.cfg.on_thr, &b.cfg.off_thr, &b.cfg.cycle_s, &budget) != 6)
        return 2;
    b.cfg.mode = (uint8_t)mode;
    b.cfg.budget = RelayBudget{budget != 0 && RELAY_BUDGET_ENABLED, RELAY_BUDGET_WEAR_PRIORITY, RELAY_BUDGET_EN_PER_S,
                               RELAY_BUDGET_REV_PER_S, RELAY_BUDGET_BUCKET_S};
    b.reset();
    char line[256];
    unsigned vertical = 0;
    if (fgets(line, sizeof(line), stdin) && sscanf(line, "%u", &vertical) == 1 && vertical)
        b.set_channel(RELAY_VERTICAL_CHANNEL, RELAY_PROPORTIONAL, RELAY_VERTICAL_CYCLE_S);
    while (fgets(line, sizeof(line), stdin)) {
        unsigned long t;
        float d[3];
        char word[8];
        if (sscanf(line, "%lu %f %f %f", &t, &d[0], &d[1], &d[2]) == 4) b.command((uint32_t)t, d);
        else if (sscanf(line, "%lu %7s", &t, word) == 2 && strcmp(word, "off") == 0) b.force_off((uint32_t)t);
        else continue;
        printf("%d %d %d\n", b.level(0), b.level(1), b.level(2));
    }
    return 0;
}
