/* Runs firmware/test/vectors.txt against the C codec and the board application. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "app.h"
#include "check.h"

#define MAXQ 32
static char outq[MAXQ][PROTO_MAX_LINE + 8];
static char execq[MAXQ][PROTO_MAX_LINE + 8];
static int nout, nexec;

static void tx(void *ctx, const char *line, uint8_t len)
{
    (void)ctx;
    CHECK(nout < MAXQ);
    memcpy(outq[nout], line, len);
    outq[nout][len - 1] = 0; /* drop '\n' */
    nout++;
}

static void on_exec(void *ctx, const char *body, uint8_t len)
{
    (void)ctx;
    CHECK(nexec < MAXQ);
    memcpy(execq[nexec], body, len);
    execq[nexec][len] = 0;
    nexec++;
}

static int pop(char (*q)[PROTO_MAX_LINE + 8], int *n, char *dst)
{
    if (*n == 0)
        return 0;
    strcpy(dst, q[0]);
    memmove(q[0], q[1], (size_t)(*n - 1) * sizeof q[0]);
    (*n)--;
    return 1;
}

/* C escapes: \n \r \\ \xNN */
static size_t unescape(const char *s, uint8_t *out)
{
    size_t n = 0;
    while (*s) {
        if (*s == '\\' && s[1] == 'n') { out[n++] = '\n'; s += 2; }
        else if (*s == '\\' && s[1] == 'r') { out[n++] = '\r'; s += 2; }
        else if (*s == '\\' && s[1] == '\\') { out[n++] = '\\'; s += 2; }
        else if (*s == '\\' && s[1] == 'x') {
            char h[3] = {s[2], s[3], 0};
            out[n++] = (uint8_t)strtoul(h, NULL, 16);
            s += 4;
        } else out[n++] = (uint8_t)*s++;
    }
    return n;
}

static const char *const ev_names[] = {"NONE", "LINE", "GARBAGE", "RESYNC", "OVERLONG"};

static void feed(struct app *a, const uint8_t *b, size_t n, uint32_t now)
{
    for (size_t i = 0; i < n; i++)
        app_rx(a, b[i], now);
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "test/vectors.txt";
    FILE *f = fopen(path, "r");
    if (!f) { perror(path); return 2; }
    static struct app a;
    char line[512], got[PROTO_MAX_LINE + 8];
    int lineno = 0, records = 0, in_session = 0;
    uint32_t cur_now = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        line[strcspn(line, "\n")] = 0;
        if (!line[0] || line[0] == '#')
            continue;
        records++;
        char *arrow = strstr(line, " => ");
        char *expect = arrow ? arrow + 4 : NULL;
        if (arrow) *arrow = 0;
        char *sp = strchr(line, ' ');
        char *arg = sp ? sp + 1 : line + strlen(line);
        if (sp) *sp = 0;
        check_context(path, lineno);
        if (!strcmp(line, "crc")) {
            char hex[8];
            snprintf(hex, sizeof hex, "%04X", proto_crc16(arg, (uint8_t)strlen(arg)));
            CHECK_STR(hex, expect);
        } else if (!strcmp(line, "frame")) {
            uint8_t b[512];
            size_t n = unescape(arg, b);
            struct fr_asm fa;
            fr_init(&fa);
            char evs[256] = "";
            for (size_t i = 0; i < n; i++) {
                enum fr_event ev = fr_push(&fa, b[i]);
                if (ev != FR_NONE) {
                    if (evs[0]) strcat(evs, " ");
                    strcat(evs, ev_names[ev]);
                }
            }
            CHECK_STR(evs, expect);
        } else if (!strcmp(line, "check")) {
            const char *body;
            uint8_t blen;
            CHECK_STR(proto_err_name(fr_check(arg, (uint8_t)strlen(arg), &body, &blen)), expect);
        } else if (!strcmp(line, "session")) {
            char cause[8];
            unsigned now, proto = PROTO_VERSION;
            CHECK(sscanf(arg, "%7s %u %u", cause, &now, &proto) >= 2);
            uint8_t rc = 0;
            while (rc < 4 && strcmp((const char *[]){"POR", "EXT", "BOR", "WDT"}[rc], cause)) rc++;
            nout = nexec = 0;
            app_init(&a, (uint8_t)proto, rc, now, tx, on_exec, NULL);
            cur_now = now;
            in_session = 1;
        } else if (!strcmp(line, "tick")) {
            unsigned now, adc;
            CHECK(in_session && sscanf(arg, "%u %u", &now, &adc) == 2);
            app_tick(&a, now, (uint16_t)adc);
            cur_now = now;
        } else if (!strcmp(line, "in") || !strcmp(line, "raw")) {
            uint8_t b[512];
            size_t n = unescape(arg, b);
            CHECK(in_session);
            feed(&a, b, n, cur_now);
            if (line[0] == 'i')
                feed(&a, (const uint8_t *)"\n", 1, cur_now);
        } else if (!strcmp(line, "out")) {
            CHECK(pop(outq, &nout, got));
            CHECK_STR(got, arg);
        } else if (!strcmp(line, "exec")) {
            CHECK(pop(execq, &nexec, got));
            CHECK_STR(got, arg);
        } else if (!strcmp(line, "end")) {
            CHECK(nout == 0);
            CHECK(nexec == 0);
            in_session = 0;
        } else {
            CHECK(!"unknown record kind");
        }
    }
    fclose(f);
    CHECK(records > 50);
    return check_report("test_vectors");
}
