// The AVR entry point: boot, then the scheduler's loop forever (the watchdog resets the
// chip within 250 ms if it ever stops coming round).
#include "app.h"

int main() {
    app_setup();
    for (;;) app_loop_once();
}
