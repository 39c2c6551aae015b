/* The simulated pneumatic plant: a 370-B-class pump filling the worm's chamber through a
 * 2-way vent valve, and the pressure sensor that reads it. */
#ifndef PLANT_H
#define PLANT_H
#include <stdint.h>

struct plant {
    double pressure_pa;   /* gauge */
    double peak_pa;       /* the highest pressure_pa since start or the last "pressure" control */
    double pump_rate_pa_s; /* pressure rise rate at full duty, empty chamber */
    double stall_pa;      /* pump stall pressure (150 kPa for the 370-B) */
    double vent_tau_s;    /* time constant of venting through the open valve */
    double leak_tau_s;    /* time constant of leakage with the valve closed (0 = none) */
    int sensor_override;  /* raw ADC value forced by a test, or -1 */
};

void plant_init(struct plant *pl);
void plant_step(struct plant *pl, double dt_s, double duty, int vent);
uint16_t plant_adc(const struct plant *pl); /* 10-bit ADC counts */
double plant_adc_mv(const struct plant *pl, double vcc_mv); /* sensor voltage */
#endif
