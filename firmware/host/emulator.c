/* Host build of the pump-driver firmware: the same application code (src/) served on a
 * pseudo-terminal, with a simulated pump, valve and chamber behind the hardware layer.
 *
 *   wormpump-emu --link PATH [--protocol N] [options: see hostctl.h]
 *
 * --protocol N makes it a board that speaks protocol versions 1..N only (default: the newest),
 * e.g. 1 for a board from before pressure targets (docs/protocol.md, "Version 2").
 *
 * Emulates an Arduino-class board: opening the port resets the board (DTR), which spends
 * --boot-ms in its bootloader (outputs off) before the firmware starts; a stalled
 * firmware ("hang" on stdin) is reset by the 250 ms hardware watchdog. Test control on
 * stdin, events on stdout: see hostctl.h. */
#define _POSIX_C_SOURCE 200809L
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "app.h"
#include "hostctl.h"
#include "plant.h"
#include "pty_port.h"

#define HW_WDT_S 0.25
#define TICK_S 0.001
#define STALL_REPLAY_S 0.5 /* the longest stall whose ticks are replayed */

struct board {
    struct app app;
    struct pty_port port;
    struct plant plant;
    int powered;       /* plugged in */
    int running;       /* firmware started (past the bootloader) */
    int hung;          /* firmware stalled: outputs frozen, no ticks, no watchdog kicks */
    double reset_at;   /* wall time of the last reset */
    double hung_at;
    uint8_t cause;
    uint8_t proto; /* the newest protocol version it speaks (--protocol) */
    double boot_s;
};

static double board_ms(const struct board *b, double now)
{
    return (now - b->reset_at) * 1000.0;
}

static void tx(void *ctx, const char *line, uint8_t len)
{
    struct board *b = ctx;
    pty_write(&b->port, line, len);
}

static void on_exec(void *ctx, const char *body, uint8_t len)
{
    struct board *b = ctx;
    printf("EXEC %u %.*s\n", (unsigned)board_ms(b, host_now_s()), (int)len, body);
    fflush(stdout);
}

static void reset(struct board *b, uint8_t cause, double now)
{
    b->running = 0;
    b->hung = 0;
    b->cause = cause;
    b->reset_at = now;
    printf("RESET %s\n", (const char *[]){"POR", "EXT", "BOR", "WDT"}[cause]);
    fflush(stdout);
}

static void outputs(const struct board *b, double *duty, int *vent)
{
    /* In reset and in the bootloader the pins float: the gate pull-down keeps the pump off
     * and the normally-open valve vents. A hung firmware leaves the pins as they were. */
    if (b->powered && (b->running || b->hung)) {
        *duty = b->app.ctl.duty / (double)DUTY_FULL;
        *vent = b->app.ctl.valve == VALVE_VENT;
    } else {
        *duty = 0.0;
        *vent = 1;
    }
}

static void status(const struct board *b, double now)
{
    double duty;
    int vent;
    outputs(b, &duty, &vent);
    printf("STATUS t=%u state=%u faults=%02X duty=%.3f vent=%d pressure=%.1f peak=%.1f connected=%d "
           "running=%d\n", (unsigned)board_ms(b, now), b->app.ctl.state, b->app.ctl.faults, duty, vent,
           b->plant.pressure_pa, b->plant.peak_pa, b->port.connected, b->running);
    fflush(stdout);
}

static void plug(struct board *b, const char *link, double now)
{
    if (pty_plug(&b->port, link)) {
        perror("pty");
        exit(1);
    }
    b->powered = 1;
    reset(b, RC_POR, now);
    printf("READY %s\n", b->port.slave);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    static struct board b;
    struct host_opts opts;
    plant_init(&b.plant);
    host_parse_args(argc, argv, 0, &opts, &b.plant);
    const char *link = opts.link;
    b.boot_s = opts.boot_s;
    b.proto = opts.proto;
    signal(SIGPIPE, SIG_IGN);
    double now = host_now_s(), next_tick = now;
    plug(&b, link, now);
    for (;;) {
        now = host_now_s();
        switch (hostctl_poll(&b.plant)) {
        case HC_UNPLUG:
            pty_unplug(&b.port);
            b.powered = b.running = b.hung = 0;
            printf("UNPLUGGED\n");
            fflush(stdout);
            break;
        case HC_REPLUG:
            if (!b.powered)
                plug(&b, link, now);
            break;
        case HC_RESET: reset(&b, RC_EXT, now); break;
        case HC_HANG:
            b.hung = b.running;
            b.running = 0;
            b.hung_at = now;
            break;
        case HC_STATUS: status(&b, now); break;
        default: break;
        }
        if (pty_poll_change(&b.port) > 0 && opts.reset_on_open && b.powered)
            reset(&b, RC_EXT, now);
        if (b.powered && !b.running && !b.hung && now - b.reset_at >= b.boot_s) {
            app_init(&b.app, b.proto, b.cause, (uint32_t)board_ms(&b, now), tx, on_exec, &b);
            b.running = 1;
        }
        if (b.hung && now - b.hung_at >= HW_WDT_S)
            reset(&b, RC_WDT, now);
        /* The ticks up to now first, then the bytes that came: a process descheduled for a
         * while (a loaded host) replays the ticks it missed, with the outputs then in force, so
         * the plant's time stays the board's uptime that telemetry reports, and a command that
         * arrived meanwhile acts from now on, not in the past. A stall beyond STALL_REPLAY_S
         * (a suspended process) is not replayed. */
        if (now - next_tick > STALL_REPLAY_S)
            next_tick = now - STALL_REPLAY_S;
        while (next_tick <= now) {
            double duty;
            int vent;
            outputs(&b, &duty, &vent);
            plant_step(&b.plant, TICK_S, duty, vent);
            if (b.running)
                app_tick(&b.app, (uint32_t)board_ms(&b, next_tick), plant_adc(&b.plant));
            next_tick += TICK_S;
        }
        uint8_t rx[256];
        ssize_t n;
        while ((n = pty_read(&b.port, rx, sizeof rx)) > 0) /* the bootloader drops bytes */
            for (ssize_t i = 0; b.running && i < n; i++)
                app_rx(&b.app, rx[i], (uint32_t)board_ms(&b, now));
        struct pollfd pf[2] = {{hostctl_fd(), POLLIN, 0}, {b.port.master, POLLIN, 0}};
        int nfds = b.port.connected ? 2 : 1;
        int wait_ms = (int)((next_tick - host_now_s()) * 1000.0) + 1;
        poll(pf, (nfds_t)nfds, wait_ms < 0 ? 0 : wait_ms);
    }
}
