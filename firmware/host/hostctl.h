/* Test-control commands read from stdin by the emulator and the simavr harness:
 *   unplug | replug | reset | hang | status | sensor <raw>|auto | pressure <pa> | leak <tau_s>
 * ("pressure" also restarts the peak that STATUS reports from that pressure).
 * Replies and events go to stdout, one line each (READY, STATUS, EXEC, RESET, ...). */
#ifndef HOSTCTL_H
#define HOSTCTL_H
#include "plant.h"

/* Command-line options both boards take:
 *   --link PATH (required) [--hex FILE (harness)] [--protocol N (emulator)] [--boot-ms N]
 *   [--no-reset-on-open] [--plant lumped|chamber]
 *   lumped: [--pump-rate PA_PER_S] [--vent-tau S]; chamber: [--flow M3_S] [--volume M3]
 *   [--orifice M] [--leak M3_S_PA]; either: [--leak-tau S] (the sealed chamber's decay)
 * (plant.h describes the models). Plant options go into pl; errors print a usage line naming
 * what was wrong and exit with status 2. */
struct host_opts {
    const char *link, *hex;
    double boot_s;
    int reset_on_open;
    uint8_t proto; /* the newest protocol version the emulated board speaks */
};
void host_parse_args(int argc, char **argv, int need_hex, struct host_opts *o, struct plant *pl);

enum hostctl_req { HC_NONE = 0, HC_UNPLUG, HC_REPLUG, HC_RESET, HC_HANG, HC_STATUS, HC_EOF };

/* Reads what is available on stdin (non-blocking); applies plant commands itself and
 * returns the next board-level request, HC_NONE if none. */
enum hostctl_req hostctl_poll(struct plant *pl);
int hostctl_fd(void);    /* stdin while it is open, else -1 (for poll) */
double host_now_s(void); /* monotonic seconds */
#endif
