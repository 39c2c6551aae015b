/* The simulated pneumatic plant: a 370-B-class pump filling the worm's chamber through a
 * 2-way vent valve, and the pressure sensor that reads it. Two models:
 *
 * PLANT_LUMPED (the default): a first-order lag, dp/dt = duty * pump_rate * (1 - p / stall),
 *   minus p / vent_tau through the open valve or p / leak_tau with it closed. Gauge p >= 0.
 *
 * PLANT_CHAMBER (--plant chamber): the twin's "dynamic" pneumatics (worm_sim/effects/
 *   pneumatics.py) in the twin's L2 body (worm_sim/tiers/dynamic.py), isothermal air in a
 *   chamber that grows with the bellows' elongation e:
 *     d[(p + pa) V]/dt = pa * (Q_pump - Q_valve - Q_leak),  V = max(V0 + A e, V0 / 10),
 *     Q_pump = duty * Q0 * (1 - p / stall) (>= 0, a check valve),
 *     Q_valve = vent * Cd * pi d^2 / 4 * sqrt(2 |p| / rho) * sign(p),  Q_leak = g * p,
 *   and e the distance of two extremes of mass m, pushed apart by the stack's spring and
 *   damper F = k (c p - e) - b de/dt and held by Coulomb friction: the pad on the ground
 *   (pumping engages the rear one, venting the front one) holds, the other extreme's casing
 *   slides at its kinetic limit and sticks within its static one. So the bellows lag the
 *   pressure while they move, overshoot a little when the pump stops, and stick during a
 *   hold, where a leak then lowers the pressure of a fixed volume until the spring's force
 *   overcomes the casing's static friction (a sawtooth of ~20 Pa). The constants are the
 *   twin's defaults of scene flat: A = pi (15 mm)^2, c = 9.5504 mm / 3 kPa, k = A / c,
 *   b = 2 N s/m, m = 0.05 kg, pads 0.9 / 0.8 and casings 0.15 / 0.125 of m g, Cd, rho, pa and
 *   the stall; the step is the tier's (the pressure coupled to the motion through the sealed
 *   air's stiffness), at a fixed 0.1 ms. Its parameters are those a calibration from a bag
 *   identifies: the free flow Q0, the rest volume V0, the orifice d, the leak g; by default
 *   the twin's. Gauge p may go below 0 (air drawn in through the open valve), never below
 *   vacuum. */
#ifndef PLANT_H
#define PLANT_H
#include <stdint.h>

enum plant_model { PLANT_LUMPED = 0, PLANT_CHAMBER = 1 };

struct plant {
    int model;             /* enum plant_model */
    double pressure_pa;    /* gauge */
    double peak_pa;        /* the highest pressure_pa since start or the last "pressure" control */
    double stall_pa;       /* pump stall pressure (150 kPa for the 370-B) */
    /* PLANT_LUMPED */
    double pump_rate_pa_s; /* pressure rise rate at full duty, empty chamber */
    double vent_tau_s;     /* time constant of venting through the open valve */
    double leak_tau_s;     /* time constant of leakage with the valve closed (0 = none) */
    /* PLANT_CHAMBER */
    double flow_m3_s;      /* pump free-air flow at duty 1, Q0 */
    double volume_m3;      /* chamber and tube volume at rest, V0 */
    double orifice_m;      /* vent orifice diameter, d */
    double leak_m3_s_pa;   /* laminar leak conductance, g */
    /* PLANT_CHAMBER's body: the extremes' travel [m] from rest, their velocities [m/s] */
    double front_x_m, rear_x_m, front_v_m_s, rear_v_m_s;
    int direction;                 /* of the actuation force: +1 pumping, -1 venting, 0 rest */
    int front_anchor, rear_anchor; /* the pad engaged at the last step */
    int front_stuck, rear_stuck;   /* at rest at the last step */
    int sensor_override;   /* raw ADC value forced by a test, or -1 */
};

void plant_init(struct plant *pl);
void plant_step(struct plant *pl, double dt_s, double duty, int vent);
/* The leak that empties the sealed chamber at rest with time constant tau_s (0 = none): the
 * "leak" test control and --leak-tau, for either model (for PLANT_CHAMBER, the time constant
 * of bellows that follow the pressure freely; stuck by friction, their volume is fixed and the
 * pressure falls about four times faster between the slips). */
void plant_set_leak_tau(struct plant *pl, double tau_s);
uint16_t plant_adc(const struct plant *pl); /* 10-bit ADC counts */
double plant_adc_mv(const struct plant *pl, double vcc_mv); /* sensor voltage */
#endif
