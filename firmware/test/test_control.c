/* Unit tests of the safety logic (control.c) beyond the protocol sessions in vectors.txt. */
#include "check.h"
#include "control.h"
#include "proto.h"

#define ZERO_PA 41 /* raw ADC reading of about 0 Pa */

static int safe(const struct control *c)
{
    return c->duty == 0 && c->valve == VALVE_VENT;
}

static void test_boot_is_safe(void)
{
    struct control c;
    ctl_init(&c);
    CHECK(c.state == CS_DISARMED && safe(&c));
    CHECK(ctl_set(&c, 0, 500, VALVE_CLOSED) == PROTO_E_STATE);
    CHECK(safe(&c));
}

static void test_watchdog_across_millis_wrap(void)
{
    struct control c;
    ctl_init(&c);
    uint32_t t0 = 0xFFFFFF00u;
    CHECK(ctl_arm(&c, t0, 300) == PROTO_OK);
    CHECK(ctl_set(&c, t0, 800, VALVE_CLOSED) == PROTO_OK);
    CHECK(ctl_tick(&c, t0 + 300, ZERO_PA) == 0); /* wraps past zero */
    CHECK(c.duty == 800);
    CHECK(ctl_tick(&c, t0 + 301, ZERO_PA) == F_LINK);
    CHECK(c.state == CS_FAULT && safe(&c));
}

static void test_feed_stamped_after_the_tick_is_no_timeout(void)
{
    struct control c;
    ctl_init(&c);
    CHECK(ctl_arm(&c, 1000, 100) == PROTO_OK);
    ctl_feed(&c, 1001);
    CHECK(ctl_tick(&c, 1000, ZERO_PA) == 0);
    CHECK(c.state == CS_ARMED);
}

/* Armed at t = 0 with a 1 s on-time limit and the pump started at 600 permille. */
static void pump_running_with_1s_limit(struct control *c)
{
    ctl_init(c);
    struct limits l = {15000, 1000, 1000};
    CHECK(ctl_limits(c, &l) == PROTO_OK);
    CHECK(ctl_arm(c, 0, 5000) == PROTO_OK);
    CHECK(ctl_set(c, 0, 600, VALVE_CLOSED) == PROTO_OK);
}

static void test_ontime_limit(void)
{
    struct control c;
    pump_running_with_1s_limit(&c);
    ctl_feed(&c, 900);
    CHECK(ctl_set(&c, 900, 700, VALVE_CLOSED) == PROTO_OK); /* still on: the clock keeps running */
    CHECK(ctl_tick(&c, 1000, ZERO_PA) == 0);
    CHECK(ctl_tick(&c, 1001, ZERO_PA) == F_ONTIME);
    CHECK(safe(&c));
}

static void test_ontime_restarts_after_pump_off(void)
{
    struct control c;
    pump_running_with_1s_limit(&c);
    CHECK(ctl_set(&c, 800, 0, VALVE_CLOSED) == PROTO_OK);
    CHECK(ctl_set(&c, 900, 600, VALVE_CLOSED) == PROTO_OK);
    ctl_feed(&c, 1800);
    CHECK(ctl_tick(&c, 1850, ZERO_PA) == 0);
    CHECK(c.duty == 600);
}

static void test_limits_and_duty_cap(void)
{
    struct control c;
    ctl_init(&c);
    struct limits bad = {45000, 1000, 1000};
    CHECK(ctl_limits(&c, &bad) == PROTO_E_RANGE);
    struct limits l = {10000, 1000, 500};
    CHECK(ctl_limits(&c, &l) == PROTO_OK);
    CHECK(ctl_arm(&c, 0, 500) == PROTO_OK);
    CHECK(ctl_limits(&c, &l) == PROTO_E_STATE);
    CHECK(ctl_set(&c, 0, 501, VALVE_CLOSED) == PROTO_E_RANGE);
    CHECK(safe(&c));
    CHECK(ctl_arm(&c, 0, 500) == PROTO_E_STATE);
}

static void test_overpressure_armed_and_sensor_glitch(void)
{
    struct control c;
    ctl_init(&c);
    CHECK(ctl_arm(&c, 0, 5000) == PROTO_OK);
    CHECK(ctl_set(&c, 0, 1000, VALVE_CLOSED) == PROTO_OK);
    /* A few implausible samples do not count as pressure and do not latch. */
    for (uint32_t t = 1; t < SENSOR_BAD_TICKS; t++)
        CHECK(ctl_tick(&c, t, 1023) == 0);
    CHECK(c.state == CS_ARMED && c.duty == 1000);
    CHECK(ctl_tick(&c, 20, ZERO_PA) == 0);
    uint8_t f = 0;
    for (uint32_t t = 21; t < 60 && !f; t++)
        f = ctl_tick(&c, t, 400); /* ~19.5 kPa > 15 kPa default limit */
    CHECK(f == F_OVERPRESSURE && safe(&c));
}

static void test_estop_latches_until_clear(void)
{
    struct control c;
    ctl_init(&c);
    CHECK(ctl_arm(&c, 0, 500) == PROTO_OK);
    ctl_estop(&c);
    CHECK(c.state == CS_FAULT && c.faults == F_ESTOP && safe(&c));
    CHECK(ctl_arm(&c, 1, 500) == PROTO_E_STATE);
    CHECK(ctl_tick(&c, 2, ZERO_PA) == 0);
    CHECK(ctl_clear(&c) == PROTO_OK);
    CHECK(c.state == CS_DISARMED && c.faults == 0 && safe(&c));
}

int main(void)
{
    test_boot_is_safe();
    test_watchdog_across_millis_wrap();
    test_feed_stamped_after_the_tick_is_no_timeout();
    test_ontime_limit();
    test_ontime_restarts_after_pump_off();
    test_limits_and_duty_cap();
    test_overpressure_armed_and_sensor_glitch();
    test_estop_latches_until_clear();
    return check_report("test_control");
}
