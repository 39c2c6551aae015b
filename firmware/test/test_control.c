/* Unit tests of the safety logic (control.c) beyond the protocol sessions in vectors.txt. */
#include "check.h"
#include "control.h"
#include "proto.h"
#include "sensor.h"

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

/* docs/protocol.md: Pa = trunc((trunc(raw * 10^6 / 1023) - 40000) / 18), i.e. the sensor's
 * Vout/Vs = 0.04 + 0.018 * P[kPa] solved for P and truncated; within 1 Pa of the exact value. */
static void test_adc_to_pa_is_the_documented_transfer_function(void)
{
    for (uint16_t raw = SENSOR_RAW_MIN; raw <= SENSOR_RAW_MAX; raw++) {
        double exact_pa = (raw / 1023.0 - 0.04) / 0.018 * 1000.0;
        int32_t pa = sensor_raw_to_pa(raw);
        CHECK(pa - exact_pa < 1.0 && exact_pa - pa < 1.0 + 1e-9);
    }
    CHECK(sensor_raw_to_pa(41) == 4);     /* the vectors' "about 0 Pa" */
}

/* The re-arm level after OVERPRESSURE: CLEAR refused at or above 90 % of the limit. */
static void test_clear_after_overpressure_waits_for_the_rearm_level(void)
{
    struct control c;
    ctl_init(&c);
    struct limits l = {10000u, 10000u, DUTY_FULL};
    CHECK(ctl_limits(&c, &l) == PROTO_OK);
    c.faults = F_OVERPRESSURE;
    c.state = CS_FAULT;
    c.have_pressure = 1;
    c.pressure_pa = 9000; /* docs/protocol.md: 90 % of the limit, not the header's symbol */
    CHECK(ctl_clear(&c) == PROTO_E_STATE);
    c.pressure_pa -= 1;
    CHECK(ctl_clear(&c) == PROTO_OK && c.faults == 0);
}

int main(void)
{
    test_adc_to_pa_is_the_documented_transfer_function();
    test_clear_after_overpressure_waits_for_the_rearm_level();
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
