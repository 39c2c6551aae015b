/* The simulated pneumatic plant: a 370-B-class pump filling the worm's chamber through a
 * 2-way vent valve, and the pressure sensor that reads it. Two models:
 *
 * PLANT_LUMPED (the default): a first-order lag, dp/dt = duty * pump_rate * (1 - p / stall),
 *   minus p / vent_tau through the open valve or p / leak_tau with it closed. Gauge p >= 0.
 *
 * PLANT_CHAMBER (--plant chamber): the twin's "dynamic" pneumatics (worm_sim/effects/
 *   pneumatics.py), isothermal air in a chamber that grows with the bellows' free elongation:
 *     d[(p + pa) V]/dt = pa * (Q_pump - Q_valve - Q_leak),  V = V0 + A * c * max(p, 0),
 *     Q_pump = duty * Q0 * (1 - p / stall) (>= 0, a check valve),
 *     Q_valve = vent * Cd * pi d^2 / 4 * sqrt(2 |p| / rho) * sign(p),  Q_leak = g * p,
 *   with the twin's constants for the bellows (A = pi (15 mm)^2, stack compliance
 *   c = 9.5504 mm / 3 kPa), Cd, rho, pa and the stall. Its parameters are those a calibration
 *   from a bag identifies: the free flow Q0, the rest volume V0, the orifice d, the leak g; by
 *   default the twin's. The bellows elongate freely (no friction, no mass), which the twin's
 *   friction changes by well under 1 % of the chamber's capacity. Gauge p may go below 0
 *   (air drawn in through the open valve), never below vacuum. */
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
    int sensor_override;   /* raw ADC value forced by a test, or -1 */
};

void plant_init(struct plant *pl);
void plant_step(struct plant *pl, double dt_s, double duty, int vent);
/* The leak that empties the sealed chamber at rest with time constant tau_s (0 = none): the
 * "leak" test control and --leak-tau, for either model. */
void plant_set_leak_tau(struct plant *pl, double tau_s);
uint16_t plant_adc(const struct plant *pl); /* 10-bit ADC counts */
double plant_adc_mv(const struct plant *pl, double vcc_mv); /* sensor voltage */
#endif
