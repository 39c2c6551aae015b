#define _POSIX_C_SOURCE 200809L
#include "hostctl.h"
#include "proto.h"
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static char buf[256];
static size_t len;
static int eof;

static enum hostctl_req parse(char *line, struct plant *pl)
{
    char *arg = strchr(line, ' ');
    if (arg)
        *arg++ = 0;
    if (!strcmp(line, "unplug")) return HC_UNPLUG;
    if (!strcmp(line, "replug")) return HC_REPLUG;
    if (!strcmp(line, "reset")) return HC_RESET;
    if (!strcmp(line, "hang")) return HC_HANG;
    if (!strcmp(line, "status")) return HC_STATUS;
    if (!strcmp(line, "sensor") && arg) {
        pl->sensor_override = strcmp(arg, "auto") ? atoi(arg) : -1;
    } else if (!strcmp(line, "pressure") && arg) {
        pl->pressure_pa = pl->peak_pa = atof(arg); /* and the peak starts again there */
    } else if (!strcmp(line, "leak") && arg) {
        pl->leak_tau_s = atof(arg);
    } else if (line[0]) {
        printf("ERROR unknown control '%s'\n", line);
        fflush(stdout);
        return HC_NONE;
    }
    printf("DONE %s\n", line);
    fflush(stdout);
    return HC_NONE;
}

enum hostctl_req hostctl_poll(struct plant *pl)
{
    if (eof)
        return HC_NONE;
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    for (;;) {
        char *nl = memchr(buf, '\n', len);
        if (nl) {
            *nl = 0;
            enum hostctl_req r = parse(buf, pl);
            size_t used = (size_t)(nl - buf) + 1;
            memmove(buf, nl + 1, len - used);
            len -= used;
            if (r != HC_NONE)
                return r;
            continue;
        }
        if (len == sizeof buf)
            len = 0; /* an absurd line: drop it */
        ssize_t r = read(0, buf + len, sizeof buf - len);
        if (r == 0) {
            eof = 1;
            return HC_EOF;
        }
        if (r < 0)
            return HC_NONE;
        len += (size_t)r;
    }
}

static void usage(const char *prog, int need_hex, const char *why)
{
    fprintf(stderr, "%s: %s\nusage: %s %s--link PATH [--boot-ms N] [--no-reset-on-open] "
            "[--pump-rate PA_PER_S] [--vent-tau S] [--leak-tau S]\n",
            prog, why, prog, need_hex ? "--hex FILE " : "[--protocol N] ");
    exit(2);
}

void host_parse_args(int argc, char **argv, int need_hex, struct host_opts *o, struct plant *pl)
{
    o->link = o->hex = NULL;
    o->boot_s = 0.2;
    o->reset_on_open = 1;
    o->proto = PROTO_VERSION;
    for (int i = 1; i < argc; i++) {
        const char *opt = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(opt, "--no-reset-on-open")) {
            o->reset_on_open = 0;
            continue;
        }
        if (!v)
            usage(argv[0], need_hex, "missing option value");
        if (!strcmp(opt, "--link")) o->link = v;
        else if (need_hex && !strcmp(opt, "--hex")) o->hex = v;
        else if (!need_hex && !strcmp(opt, "--protocol")) {
            int n = atoi(v);
            if (n < PROTO_VERSION_MIN || n > PROTO_VERSION || strspn(v, "0123456789") != strlen(v))
                usage(argv[0], need_hex, "--protocol: not a protocol version this firmware speaks");
            o->proto = (uint8_t)n;
        }
        else if (!strcmp(opt, "--boot-ms")) o->boot_s = atof(v) / 1000.0;
        else if (!strcmp(opt, "--pump-rate")) pl->pump_rate_pa_s = atof(v);
        else if (!strcmp(opt, "--vent-tau")) pl->vent_tau_s = atof(v);
        else if (!strcmp(opt, "--leak-tau")) pl->leak_tau_s = atof(v);
        else usage(argv[0], need_hex, "unknown option");
        i++;
    }
    if (!o->link || (need_hex && !o->hex))
        usage(argv[0], need_hex, "missing a required option");
}

int hostctl_fd(void)
{
    return eof ? -1 : 0;
}

double host_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}
