#include "app.h"

static const char *const cause_names[] = {"POR", "EXT", "BOR", "WDT"};
static const char *const fault_names[FAULT_BIT_COUNT] = {"LINK", "OVERPRESSURE", "ONTIME", "SENSOR", "ESTOP"};

static void send(struct app *a, struct line_out *o)
{
    uint8_t n = lo_end(o);
    if (n)
        a->tx(a->ctx, o->buf, n);
}

static void set_rate(struct app *a, uint16_t hz)
{
    a->tlm_period_ms = hz ? (uint16_t)(1000u / hz) : 0;
    a->next_tlm_ms = a->now;
}

void app_init(struct app *a, uint8_t proto_max, uint8_t reset_cause, uint32_t now, app_tx_fn tx,
              app_exec_fn on_exec, void *ctx)
{
    ctl_init(&a->ctl);
    fr_init(&a->fa);
    a->tx = tx;
    a->on_exec = on_exec;
    a->ctx = ctx;
    a->reset_cause = reset_cause < 4 ? reset_cause : RC_POR;
    a->proto_max =
        proto_max < PROTO_VERSION_MIN || proto_max > PROTO_VERSION ? PROTO_VERSION : proto_max;
    a->proto = PROTO_VERSION_MIN;
    a->last_seq = 0;
    a->last_ok = 0;
    a->now = now;
    set_rate(a, TLM_DEFAULT_HZ);
    struct line_out o;
    lo_begin(&o);
    lo_str(&o, "E BOOT");
    lo_u32(&o, a->proto_max);
    lo_str(&o, FW_NAME);
    lo_str(&o, FW_VERSION);
    lo_str(&o, cause_names[a->reset_cause]);
    send(a, &o);
}

/* Parses args[i] as an unsigned number within [lo, hi]. */
static uint8_t arg(const struct tokens *t, uint8_t i, uint16_t lo, uint16_t hi, uint16_t *v)
{
    uint8_t e = parse_u16(t->tok[i], 65535u, v);
    if (e == PROTO_OK && (*v < lo || *v > hi))
        e = PROTO_E_RANGE;
    return e;
}

struct verb {
    const char *name;
    uint8_t nargs;
    uint8_t since; /* the protocol version that added it: UNKNOWN in an older session */
};
enum { V_HELLO, V_ARM, V_DISARM, V_SET, V_LIM, V_RATE, V_PING, V_ESTOP, V_CLEAR, V_INFLATE,
       V_COUNT };
static const struct verb verbs[V_COUNT] = {
    {"HELLO", 1, 1}, {"ARM", 1, 1},  {"DISARM", 0, 1}, {"SET", 2, 1},   {"LIM", 3, 1},
    {"RATE", 1, 1},  {"PING", 0, 1}, {"ESTOP", 0, 1},  {"CLEAR", 0, 1},
    {"INFLATE", 2, PROTO_TARGETS},
};

static uint8_t streq(const char *x, const char *y)
{
    while (*x && *x == *y)
        x++, y++;
    return *x == *y;
}

/* Executes tokens [seq, verb, args...]; appends any reply payload after "OK". */
static uint8_t execute(struct app *a, const struct tokens *t, struct line_out *o)
{
    uint8_t v = 0;
    while (v < V_COUNT && !streq(t->tok[1], verbs[v].name))
        v++;
    if (v == V_COUNT || verbs[v].since > a->proto)
        return PROTO_E_UNKNOWN;
    if (t->n != 2 + verbs[v].nargs)
        return PROTO_E_SYNTAX;
    uint16_t x, y, z;
    uint8_t e;
    switch (v) {
    case V_HELLO:
        if ((e = parse_u16(t->tok[2], 65535u, &x)) != PROTO_OK)
            return e;
        if (x < PROTO_VERSION_MIN || x > a->proto_max)
            return PROTO_E_VERSION;
        /* A new session starts as after boot, but latched faults stay latched. */
        a->proto = (uint8_t)x;
        ctl_disarm(&a->ctl);
        ctl_default(&a->ctl); /* cannot fail: disarmed now */
        set_rate(a, TLM_DEFAULT_HZ);
        lo_u32(o, x);
        lo_str(o, FW_NAME);
        lo_str(o, FW_VERSION);
        lo_str(o, cause_names[a->reset_cause]);
        return PROTO_OK;
    case V_ARM:
        if ((e = arg(t, 2, ARM_TIMEOUT_MIN, ARM_TIMEOUT_MAX, &x)) != PROTO_OK)
            return e;
        return ctl_arm(&a->ctl, a->now, x);
    case V_DISARM:
        ctl_disarm(&a->ctl);
        return PROTO_OK;
    case V_SET:
        if ((e = arg(t, 2, 0, DUTY_FULL, &x)) != PROTO_OK || (e = arg(t, 3, 0, VALVE_VENT, &y)) != PROTO_OK)
            return e;
        return ctl_set(&a->ctl, a->now, x, (uint8_t)y);
    case V_LIM: {
        if ((e = arg(t, 2, LIM_PRESSURE_MIN, LIM_PRESSURE_MAX, &x)) != PROTO_OK ||
            (e = arg(t, 3, LIM_ONTIME_MIN, LIM_ONTIME_MAX, &y)) != PROTO_OK ||
            (e = arg(t, 4, 0, DUTY_FULL, &z)) != PROTO_OK)
            return e;
        struct limits l = {x, y, z};
        return ctl_limits(&a->ctl, &l);
    }
    case V_RATE:
        if ((e = arg(t, 2, 0, TLM_MAX_HZ, &x)) != PROTO_OK)
            return e;
        set_rate(a, x);
        return PROTO_OK;
    case V_INFLATE:
        if ((e = arg(t, 2, 1, DUTY_FULL, &x)) != PROTO_OK ||
            (e = arg(t, 3, 1, LIM_PRESSURE_MAX, &y)) != PROTO_OK)
            return e;
        return ctl_inflate(&a->ctl, a->now, x, y);
    case V_PING:
        return PROTO_OK;
    case V_ESTOP:
        ctl_estop(&a->ctl);
        return PROTO_OK;
    default: /* V_CLEAR */
        return ctl_clear(&a->ctl);
    }
}

static void reply_unaddressed(struct app *a, uint8_t err)
{
    struct line_out o;
    lo_begin(&o);
    lo_str(&o, "? ERR");
    lo_str(&o, proto_err_name(err));
    send(a, &o);
}

static void handle_line(struct app *a)
{
    const char *body;
    uint8_t blen;
    uint8_t e = fr_check(a->fa.buf, a->fa.len, &body, &blen);
    struct tokens t;
    uint16_t seq;
    if (e == PROTO_OK && (tok_split(&t, body, blen) < 2 || parse_u16(t.tok[0], 65535u, &seq) != PROTO_OK))
        e = PROTO_E_SYNTAX;
    if (e != PROTO_OK) {
        reply_unaddressed(a, e);
        return;
    }
    if (seq == 0) {
        /* Reserved: refused, and the remembered seq and reply stay as they were. */
        struct line_out r;
        lo_begin(&r);
        lo_u32(&r, 0);
        lo_str(&r, "ERR");
        lo_str(&r, proto_err_name(PROTO_E_RANGE));
        send(a, &r);
        return;
    }
    if (seq == a->last_seq && !streq(t.tok[1], "HELLO")) {
        /* A retransmission: answer again, do not execute again. */
        if (a->last_ok)
            ctl_feed(&a->ctl, a->now);
        a->tx(a->ctx, a->last_reply.buf, a->last_reply.len);
        return;
    }
    struct line_out *o = &a->last_reply;
    lo_begin(o);
    lo_u32(o, seq);
    lo_str(o, "OK");
    e = execute(a, &t, o);
    if (e == PROTO_OK) {
        ctl_feed(&a->ctl, a->now);
        if (a->on_exec)
            a->on_exec(a->ctx, body, blen);
    } else {
        lo_begin(o);
        lo_u32(o, seq);
        lo_str(o, "ERR");
        lo_str(o, proto_err_name(e));
    }
    if (streq(t.tok[1], "HELLO") && e == PROTO_OK)
        seq = 0; /* a new session: forget the previous host's sequence */
    a->last_seq = seq;
    a->last_ok = e == PROTO_OK;
    if (lo_end(o))
        a->tx(a->ctx, o->buf, o->len);
}

void app_rx(struct app *a, uint8_t c, uint32_t now)
{
    a->now = now;
    enum fr_event ev = fr_push(&a->fa, c);
    if (ev == FR_LINE)
        handle_line(a);
    else if (ev == FR_OVERLONG)
        reply_unaddressed(a, PROTO_E_SYNTAX);
}

static void telemetry(struct app *a)
{
    struct line_out o;
    const struct control *c = &a->ctl;
    lo_begin(&o);
    lo_str(&o, "T");
    lo_u32(&o, a->now);
    lo_i32(&o, c->pressure_pa);
    lo_u32(&o, c->duty);
    lo_u32(&o, c->valve);
    lo_u32(&o, c->state);
    lo_hex8(&o, c->faults);
    lo_u32(&o, a->last_seq);
    if (a->proto >= PROTO_TARGETS)
        lo_u32(&o, c->target_pa);
    send(a, &o);
}

void app_tick(struct app *a, uint32_t now, uint16_t adc_raw)
{
    a->now = now;
    uint8_t to_target = a->ctl.target_pa && a->ctl.duty;
    uint8_t fresh = ctl_tick(&a->ctl, now, adc_raw);
    /* The pump stopped at INFLATE's target in this tick (not by a fault). */
    uint8_t cut = to_target && !a->ctl.duty && a->ctl.state == CS_ARMED;
    /* One event per newly latched bit, lowest bit first, each with the whole flag set. */
    for (uint8_t bit = 0; bit < FAULT_BIT_COUNT; bit++) {
        if (!(fresh & (1u << bit)))
            continue;
        struct line_out o;
        lo_begin(&o);
        lo_str(&o, "E FAULT");
        lo_hex8(&o, a->ctl.faults);
        lo_str(&o, fault_names[bit]);
        send(a, &o);
    }
    uint8_t due = a->tlm_period_ms && (int32_t)(now - a->next_tlm_ms) >= 0;
    if (due || (cut && a->tlm_period_ms))
        telemetry(a); /* a cut-off is told at once, out of period; the period runs on */
    if (due) {
        a->next_tlm_ms += a->tlm_period_ms;
        if ((int32_t)(now - a->next_tlm_ms) >= 0)
            a->next_tlm_ms = now + a->tlm_period_ms; /* fell behind: do not burst */
    }
}
