#define _POSIX_C_SOURCE 200809L
#include "hostctl.h"
#include "proto.h"
#include <fcntl.h>
#include <math.h>
#include <stddef.h>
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
        plant_set_leak_tau(pl, atof(arg));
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

static void usage(const char *prog, int need_hex, const char *why);

/* The plant parameters a command-line option sets, and the model each belongs to. */
struct plant_option {
    const char *name;
    size_t offset;  /* of its double in struct plant */
    int positive;   /* > 0, else >= 0 */
    int model;      /* enum plant_model */
};
static const struct plant_option PLANT_OPTIONS[] = {
    {"--pump-rate", offsetof(struct plant, pump_rate_pa_s), 1, PLANT_LUMPED},
    {"--vent-tau", offsetof(struct plant, vent_tau_s), 1, PLANT_LUMPED},
    {"--flow", offsetof(struct plant, flow_m3_s), 0, PLANT_CHAMBER},
    {"--volume", offsetof(struct plant, volume_m3), 1, PLANT_CHAMBER},
    {"--orifice", offsetof(struct plant, orifice_m), 0, PLANT_CHAMBER},
    {"--leak", offsetof(struct plant, leak_m3_s_pa), 0, PLANT_CHAMBER},
};

static const struct plant_option *plant_option(const char *name)
{
    for (size_t i = 0; i < sizeof PLANT_OPTIONS / sizeof PLANT_OPTIONS[0]; i++)
        if (!strcmp(name, PLANT_OPTIONS[i].name))
            return &PLANT_OPTIONS[i];
    return NULL;
}

/* A finite number >= 0 (> 0 if positive), or a usage error naming the option. */
static double number(const char *prog, int need_hex, const char *opt, const char *v, int positive)
{
    char *end;
    double x = strtod(v, &end);
    if (end == v || *end || !isfinite(x) || x < 0.0 || (positive && x == 0.0)) {
        char why[96];
        snprintf(why, sizeof why, "%s: %s is not a %s number", opt, v,
                 positive ? "positive" : "non-negative");
        usage(prog, need_hex, why);
    }
    return x;
}

static void usage(const char *prog, int need_hex, const char *why)
{
    fprintf(stderr, "%s: %s\nusage: %s %s--link PATH [--boot-ms N] [--no-reset-on-open] "
            "[--plant lumped|chamber] [--pump-rate PA_PER_S] [--vent-tau S] [--leak-tau S] "
            "[--flow M3_S] [--volume M3] [--orifice M] [--leak M3_S_PA]\n",
            prog, why, prog, need_hex ? "--hex FILE " : "[--protocol N] ");
    exit(2);
}

void host_parse_args(int argc, char **argv, int need_hex, struct host_opts *o, struct plant *pl)
{
    o->link = o->hex = NULL;
    o->boot_s = 0.2;
    o->reset_on_open = 1;
    o->proto = PROTO_VERSION;
    double leak_tau_s = -1.0; /* not given */
    int leak_given = 0;
    const char *model_opt[2] = {NULL, NULL}; /* the last option given of each plant model */
    const struct plant_option *po;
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
        else if (!strcmp(opt, "--plant")) {
            if (strcmp(v, "lumped") && strcmp(v, "chamber"))
                usage(argv[0], need_hex, "--plant: lumped or chamber");
            pl->model = strcmp(v, "chamber") ? PLANT_LUMPED : PLANT_CHAMBER;
        }
        else if (!strcmp(opt, "--leak-tau")) leak_tau_s = number(argv[0], need_hex, opt, v, 0);
        else if ((po = plant_option(opt))) {
            *(double *)((char *)pl + po->offset) = number(argv[0], need_hex, opt, v, po->positive);
            model_opt[po->model] = opt;
            leak_given |= po->offset == offsetof(struct plant, leak_m3_s_pa);
        }
        else usage(argv[0], need_hex, "unknown option");
        i++;
    }
    const char *foreign = model_opt[pl->model == PLANT_CHAMBER ? PLANT_LUMPED : PLANT_CHAMBER];
    if (foreign) {
        char why[96];
        snprintf(why, sizeof why, "%s: not an option of the %s plant (--plant)", foreign,
                 pl->model == PLANT_CHAMBER ? "chamber" : "lumped");
        usage(argv[0], need_hex, why);
    }
    if (leak_tau_s >= 0.0 && leak_given)
        usage(argv[0], need_hex, "--leak-tau and --leak: give one leak, not both");
    if (leak_tau_s >= 0.0)
        plant_set_leak_tau(pl, leak_tau_s); /* after --volume, which the conductance scales with */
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
