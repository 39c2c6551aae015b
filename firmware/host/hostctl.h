/* Test-control commands read from stdin by the emulator and the simavr harness:
 *   unplug | replug | reset | hang | status | sensor <raw>|auto | pressure <pa> | leak <tau_s>
 * Replies and events go to stdout, one line each (READY, STATUS, EXEC, RESET, ...). */
#ifndef HOSTCTL_H
#define HOSTCTL_H
#include "plant.h"

enum hostctl_req { HC_NONE = 0, HC_UNPLUG, HC_REPLUG, HC_RESET, HC_HANG, HC_STATUS, HC_EOF };

/* Reads what is available on stdin (non-blocking); applies plant commands itself and
 * returns the next board-level request, HC_NONE if none. */
enum hostctl_req hostctl_poll(struct plant *pl);
int hostctl_fd(void);    /* stdin while it is open, else -1 (for poll) */
double host_now_s(void); /* monotonic seconds */
#endif
