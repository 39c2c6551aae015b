/* The pump driver's application: byte stream in, replies/telemetry/events out, outputs
 * held in the control block. Hardware-free; the HAL (AVR or host emulator) calls it. */
#ifndef APP_H
#define APP_H
#include <stdint.h>
#include "control.h"
#include "proto.h"

#define FW_NAME "wormpump"
#define FW_VERSION "1.1.0"
#define TLM_DEFAULT_HZ 50u
#define TLM_MAX_HZ 200u

enum reset_cause { RC_POR = 0, RC_EXT, RC_BOR, RC_WDT };

typedef void (*app_tx_fn)(void *ctx, const char *line, uint8_t len);
/* Called with the body of every command that is executed (not for retransmissions). */
typedef void (*app_exec_fn)(void *ctx, const char *body, uint8_t len);

struct app {
    struct control ctl;
    struct fr_asm fa;
    app_tx_fn tx;
    app_exec_fn on_exec;
    void *ctx;
    uint8_t reset_cause;
    uint8_t proto_max; /* the newest version it accepts: PROTO_VERSION, less to emulate an old board */
    uint8_t proto;     /* the version of the current session: 1 until a HELLO says otherwise */
    uint16_t last_seq; /* 0 = none since boot or HELLO */
    uint8_t last_ok;
    struct line_out last_reply;
    uint16_t tlm_period_ms;
    uint32_t next_tlm_ms;
    uint32_t now;
};

/* proto_max: the newest protocol version to speak, PROTO_VERSION_MIN..PROTO_VERSION (a board
 * firmware passes PROTO_VERSION; the emulator less, to stand in for an older board). */
void app_init(struct app *a, uint8_t proto_max, uint8_t reset_cause, uint32_t now, app_tx_fn tx,
              app_exec_fn on_exec, void *ctx);
void app_rx(struct app *a, uint8_t c, uint32_t now); /* one received byte at time now */
void app_tick(struct app *a, uint32_t now, uint16_t adc_raw);
#endif
