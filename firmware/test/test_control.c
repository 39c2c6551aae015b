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

/* The raw ADC reading of a chamber at pressure_pa, rounded as a 10-bit converter does. */
static uint16_t raw_of(double pressure_pa)
{
    double ratio = SENSOR_OFFSET_RATIO + SENSOR_RATIO_PER_PA * pressure_pa;
    return (uint16_t)(ratio * SENSOR_RAW_FULL + 0.5);
}

/* INFLATE pumps with the valve closed until the board's own (filtered) reading is within half
 * an ADC count of the target, and in that tick stops the pump and keeps the valve closed:
 * hold, still armed. The chamber rises 4 Pa per tick (the emulated pump at full duty). */
static void test_inflate_stops_the_pump_in_the_tick_the_reading_reaches_the_target(void)
{
    struct control c;
    ctl_init(&c);
    CHECK(ctl_arm(&c, 0, 5000) == PROTO_OK);
    CHECK(ctl_inflate(&c, 0, 800, 3000) == PROTO_OK);
    CHECK(c.duty == 800 && c.valve == VALVE_CLOSED && c.target_pa == 3000);
    const int32_t near_pa = 3000 - 27; /* docs/protocol.md: half a count, not the header's symbol */
    uint32_t t = 1, cut_at = 0;
    for (; t < 2000 && !cut_at; t++) {
        int32_t before = c.pressure_pa;
        CHECK(ctl_tick(&c, t, raw_of(4.0 * t)) == 0);
        if (c.pressure_pa >= near_pa)
            cut_at = t;
        else
            CHECK(c.duty == 800 && c.valve == VALVE_CLOSED);
        CHECK(before < near_pa); /* it ran until the tick the reading got there, not beyond */
    }
    CHECK(cut_at > 0);
    CHECK(c.state == CS_ARMED && c.duty == 0 && c.valve == VALVE_CLOSED && c.target_pa == 3000);
    CHECK(c.pressure_pa < 3000 + 27); /* the reading at the cut: within half a count */
    /* The true pressure at the cut: within a count below (a reading half a count low, of a
     * pressure half a count below it) and the rise of four ticks above. */
    CHECK(4.0 * cut_at >= 3000.0 - 2 * 27.2 && 4.0 * cut_at <= 3000.0 + 16.0);
    /* It stays off: a leak taking the reading back below the target does not restart it. */
    for (uint32_t k = 0; k < 200; k++, t++)
        CHECK(ctl_tick(&c, t, raw_of(2500.0)) == 0);
    CHECK(c.state == CS_ARMED && c.duty == 0 && c.valve == VALVE_CLOSED);
    /* A new INFLATE above the reading pumps again; one at or below it stops at once. */
    CHECK(ctl_inflate(&c, t, 800, 3000) == PROTO_OK && c.duty == 800);
    CHECK(ctl_inflate(&c, t, 800, 2000) == PROTO_OK && c.duty == 0 && c.valve == VALVE_CLOSED);
    /* SET replaces INFLATE: no target, the pump runs as commanded past any pressure. */
    CHECK(ctl_set(&c, t, 800, VALVE_CLOSED) == PROTO_OK && c.target_pa == 0);
    for (uint32_t k = 0; k < 100; k++, t++)
        CHECK(ctl_tick(&c, t, raw_of(3000.0 + 40.0 * k)) == 0);
    CHECK(c.duty == 800);
}

static void test_inflate_arguments_and_state(void)
{
    struct control c;
    ctl_init(&c);
    struct limits l = {8000, 5000, 700};
    CHECK(ctl_limits(&c, &l) == PROTO_OK);
    CHECK(ctl_inflate(&c, 0, 500, 3000) == PROTO_E_STATE); /* disarmed */
    CHECK(ctl_inflate(&c, 0, 701, 3000) == PROTO_E_RANGE); /* range errors win over state */
    CHECK(ctl_arm(&c, 0, 500) == PROTO_OK);
    CHECK(ctl_inflate(&c, 0, 0, 3000) == PROTO_E_RANGE);    /* no pump: nothing to stop */
    CHECK(ctl_inflate(&c, 0, 701, 3000) == PROTO_E_RANGE);  /* above the LIM duty */
    CHECK(ctl_inflate(&c, 0, 500, 0) == PROTO_E_RANGE);     /* no target */
    CHECK(ctl_inflate(&c, 0, 500, 8001) == PROTO_E_RANGE);  /* above the LIM pressure */
    CHECK(safe(&c) && c.target_pa == 0);                   /* refused: nothing moved */
    CHECK(ctl_inflate(&c, 0, 700, 8000) == PROTO_OK && c.target_pa == 8000);
    ctl_disarm(&c);
    CHECK(safe(&c) && c.target_pa == 0);
}

/* The board's own limits are the same under INFLATE as under SET. */
static void test_inflate_keeps_the_limits(void)
{
    struct control c;
    /* on-time: a target not reached in time is an ONTIME fault, as a SET pump would be */
    pump_running_with_1s_limit(&c);
    CHECK(ctl_inflate(&c, 0, 600, 10000) == PROTO_OK);
    ctl_feed(&c, 900);
    CHECK(ctl_tick(&c, 1000, raw_of(2000.0)) == 0 && c.duty == 600);
    CHECK(ctl_tick(&c, 1001, raw_of(2000.0)) == F_ONTIME);
    CHECK(c.state == CS_FAULT && safe(&c) && c.target_pa == 0);
    /* link watchdog */
    ctl_init(&c);
    CHECK(ctl_arm(&c, 0, 100) == PROTO_OK);
    CHECK(ctl_inflate(&c, 0, 800, 3000) == PROTO_OK);
    CHECK(ctl_tick(&c, 100, ZERO_PA) == 0 && c.duty == 800);
    CHECK(ctl_tick(&c, 101, ZERO_PA) == F_LINK && safe(&c));
    /* over-pressure: a reading above the LIM pressure faults even with the target at the limit */
    ctl_init(&c);
    struct limits l = {5000, 5000, 1000};
    CHECK(ctl_limits(&c, &l) == PROTO_OK);
    CHECK(ctl_arm(&c, 0, 500) == PROTO_OK);
    CHECK(ctl_inflate(&c, 0, 1000, 5000) == PROTO_OK);
    CHECK(ctl_tick(&c, 1, raw_of(5200.0)) == F_OVERPRESSURE);
    CHECK(c.state == CS_FAULT && safe(&c) && c.target_pa == 0);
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
    test_inflate_stops_the_pump_in_the_tick_the_reading_reaches_the_target();
    test_inflate_arguments_and_state();
    test_inflate_keeps_the_limits();
    return check_report("test_control");
}
