#include "plant.h"
#include "sensor.h"
#include <math.h>

/* The twin's constants (worm_sim/effects/pneumatics.py, bellows.py defaults). */
#define PI 3.14159265358979323846
#define ATMOSPHERE_PA 101325.0
#define AIR_DENSITY_KG_M3 1.204
#define ORIFICE_CD 0.6
#define BELLOWS_AREA_M2 (PI * 0.015 * 0.015)
#define STACK_COMPLIANCE_M_PER_PA (9.5504e-3 / 3000.0)
#define CHAMBER_SUBSTEPS 10 /* explicit steps per plant step: 0.1 ms at the 1 ms tick */

void plant_init(struct plant *pl)
{
    pl->model = PLANT_LUMPED;
    pl->pressure_pa = 0.0;
    pl->peak_pa = 0.0;
    pl->stall_pa = 150000.0;
    pl->pump_rate_pa_s = 4000.0;
    pl->vent_tau_s = 0.15;
    pl->leak_tau_s = 0.0;
    pl->flow_m3_s = 1.0e-3 / 60.0;
    pl->volume_m3 = 60e-6;
    pl->orifice_m = 1.0e-3;
    pl->leak_m3_s_pa = 2e-11;
    pl->sensor_override = -1;
}

void plant_set_leak_tau(struct plant *pl, double tau_s)
{
    pl->leak_tau_s = tau_s;
    /* sealed, at rest: (V0 + (p + pa) A c) dp/dt = -pa g p, so tau = capacity / (pa g) */
    double capacity = pl->volume_m3 + ATMOSPHERE_PA * BELLOWS_AREA_M2 * STACK_COMPLIANCE_M_PER_PA;
    pl->leak_m3_s_pa = tau_s > 0.0 ? capacity / (ATMOSPHERE_PA * tau_s) : 0.0;
}

static double chamber_rate(const struct plant *pl, double p, double duty, int vent)
{
    double pump = duty * pl->flow_m3_s * (1.0 - p / pl->stall_pa);
    double area = 0.25 * PI * pl->orifice_m * pl->orifice_m;
    double valve = vent ? ORIFICE_CD * area * sqrt(2.0 * fabs(p) / AIR_DENSITY_KG_M3) : 0.0;
    double flow = (pump > 0.0 ? pump : 0.0) - (p < 0.0 ? -valve : valve) - pl->leak_m3_s_pa * p;
    double dv_dp = p > 0.0 ? BELLOWS_AREA_M2 * STACK_COMPLIANCE_M_PER_PA : 0.0;
    double volume = pl->volume_m3 + dv_dp * p;
    return ATMOSPHERE_PA * flow / (volume + (p + ATMOSPHERE_PA) * dv_dp);
}

static void chamber_step(struct plant *pl, double dt_s, double duty, int vent)
{
    double p = pl->pressure_pa, h = dt_s / CHAMBER_SUBSTEPS;
    for (int i = 0; i < CHAMBER_SUBSTEPS; i++)
        p += h * chamber_rate(pl, p, duty, vent);
    pl->pressure_pa = p < -ATMOSPHERE_PA ? -ATMOSPHERE_PA : p;
}

static void lumped_step(struct plant *pl, double dt_s, double duty, int vent)
{
    double p = pl->pressure_pa;
    double dp = duty * pl->pump_rate_pa_s * (1.0 - p / pl->stall_pa);
    if (vent)
        dp -= p / pl->vent_tau_s;
    else if (pl->leak_tau_s > 0.0)
        dp -= p / pl->leak_tau_s;
    p += dp * dt_s;
    pl->pressure_pa = p < 0.0 ? 0.0 : p;
}

void plant_step(struct plant *pl, double dt_s, double duty, int vent)
{
    if (pl->model == PLANT_CHAMBER)
        chamber_step(pl, dt_s, duty, vent);
    else
        lumped_step(pl, dt_s, duty, vent);
    if (pl->pressure_pa > pl->peak_pa)
        pl->peak_pa = pl->pressure_pa;
}

static double ratio(const struct plant *pl)
{
    double r = SENSOR_OFFSET_RATIO + SENSOR_RATIO_PER_PA * pl->pressure_pa;
    return r > 1.0 ? 1.0 : r < 0.0 ? 0.0 : r;
}

uint16_t plant_adc(const struct plant *pl)
{
    if (pl->sensor_override >= 0)
        return (uint16_t)pl->sensor_override;
    return (uint16_t)(ratio(pl) * SENSOR_RAW_FULL + 0.5);
}

double plant_adc_mv(const struct plant *pl, double vcc_mv)
{
    if (pl->sensor_override >= 0)
        return pl->sensor_override * vcc_mv / SENSOR_RAW_FULL;
    return ratio(pl) * vcc_mv;
}
