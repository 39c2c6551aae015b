#include "control.h"
#include "proto.h"
#include "sensor.h"

const struct limits ctl_default_limits = {15000u, 10000u, DUTY_FULL};

static void go_safe(struct control *c)
{
    c->duty = 0;
    c->valve = VALVE_VENT;
    c->target_pa = 0;
}

/* INFLATE's cut-off on the filtered pressure (the one the limits and telemetry use), once it
 * is within half an ADC count of the target: the nearest reading to it. */
static void cut_at_target(struct control *c)
{
    if (c->target_pa && c->duty && c->have_pressure &&
        c->pressure_pa >= (int32_t)c->target_pa - SENSOR_HALF_COUNT_PA)
        c->duty = 0; /* the valve stays closed: hold */
}

void ctl_init(struct control *c)
{
    c->state = CS_DISARMED;
    c->faults = 0;
    c->lim = ctl_default_limits;
    c->arm_timeout_ms = 0;
    c->last_feed_ms = 0;
    c->pump_on_since_ms = 0;
    c->pressure_pa = 0;
    c->have_pressure = 0;
    c->sensor_bad = 0;
    go_safe(c);
}

uint8_t ctl_arm(struct control *c, uint32_t now, uint16_t timeout_ms)
{
    if (timeout_ms < ARM_TIMEOUT_MIN || timeout_ms > ARM_TIMEOUT_MAX)
        return PROTO_E_RANGE;
    if (c->state != CS_DISARMED)
        return PROTO_E_STATE;
    c->state = CS_ARMED;
    c->arm_timeout_ms = timeout_ms;
    c->last_feed_ms = now;
    go_safe(c); /* arming alone moves nothing */
    return PROTO_OK;
}

void ctl_disarm(struct control *c)
{
    if (c->state == CS_ARMED)
        c->state = CS_DISARMED;
    go_safe(c);
}

uint8_t ctl_set(struct control *c, uint32_t now, uint16_t duty, uint8_t valve)
{
    if (duty > DUTY_FULL || duty > c->lim.max_duty || valve > VALVE_VENT)
        return PROTO_E_RANGE;
    if (c->state != CS_ARMED)
        return PROTO_E_STATE;
    if (duty > 0 && c->duty == 0)
        c->pump_on_since_ms = now;
    c->duty = duty;
    c->valve = valve;
    c->target_pa = 0;
    return PROTO_OK;
}

uint8_t ctl_inflate(struct control *c, uint32_t now, uint16_t duty, uint16_t target_pa)
{
    if (duty == 0 || target_pa == 0 || target_pa > c->lim.max_pressure_pa)
        return PROTO_E_RANGE;
    uint8_t e = ctl_set(c, now, duty, VALVE_CLOSED);
    if (e != PROTO_OK)
        return e;
    c->target_pa = target_pa;
    cut_at_target(c);
    return PROTO_OK;
}

uint8_t ctl_limits(struct control *c, const struct limits *l)
{
    if (l->max_pressure_pa < LIM_PRESSURE_MIN || l->max_pressure_pa > LIM_PRESSURE_MAX ||
        l->max_on_ms < LIM_ONTIME_MIN || l->max_on_ms > LIM_ONTIME_MAX || l->max_duty > DUTY_FULL)
        return PROTO_E_RANGE;
    if (c->state == CS_ARMED)
        return PROTO_E_STATE;
    c->lim = *l;
    return PROTO_OK;
}

uint8_t ctl_default(struct control *c)
{
    return ctl_limits(c, &ctl_default_limits);
}

static uint8_t latch(struct control *c, uint8_t fault)
{
    uint8_t fresh = (uint8_t)(fault & ~c->faults);
    c->faults |= fault;
    c->state = CS_FAULT;
    go_safe(c);
    return fresh;
}

void ctl_estop(struct control *c)
{
    latch(c, F_ESTOP);
}

uint8_t ctl_clear(struct control *c)
{
    if ((c->faults & F_OVERPRESSURE) &&
        c->pressure_pa >= (int32_t)c->lim.max_pressure_pa * CLEAR_REARM_PERMILLE / 1000)
        return PROTO_E_STATE;
    if (c->sensor_bad)
        return PROTO_E_STATE;
    c->faults = 0;
    c->state = CS_DISARMED;
    go_safe(c);
    return PROTO_OK;
}

void ctl_feed(struct control *c, uint32_t now)
{
    c->last_feed_ms = now;
}

uint8_t ctl_tick(struct control *c, uint32_t now, uint16_t adc_raw)
{
    uint8_t fresh = 0;
    if (adc_raw < SENSOR_RAW_MIN || adc_raw > SENSOR_RAW_MAX) {
        if (c->sensor_bad < SENSOR_BAD_TICKS)
            c->sensor_bad++;
        if (c->sensor_bad >= SENSOR_BAD_TICKS)
            fresh |= latch(c, F_SENSOR);
    } else {
        int32_t p = sensor_raw_to_pa(adc_raw);
        c->sensor_bad = 0;
        if (!c->have_pressure) {
            c->pressure_pa = p;
            c->have_pressure = 1;
        }
        c->pressure_pa += (p - c->pressure_pa) / 4; /* ~4 ms time constant at 1 kHz */
    }
    /* Over-pressure vents in every state, armed or not. */
    if (c->have_pressure && c->pressure_pa > (int32_t)c->lim.max_pressure_pa)
        fresh |= latch(c, F_OVERPRESSURE);
    /* Signed differences: a feed stamped just after this tick's time is not a timeout. */
    if (c->state == CS_ARMED) {
        cut_at_target(c);
        if ((int32_t)(now - c->last_feed_ms) > (int32_t)c->arm_timeout_ms)
            fresh |= latch(c, F_LINK);
        else if (c->duty > 0 && (int32_t)(now - c->pump_on_since_ms) > (int32_t)c->lim.max_on_ms)
            fresh |= latch(c, F_ONTIME);
    }
    if (c->state != CS_ARMED)
        go_safe(c);
    return fresh;
}
