#include "plant.h"
#include "sensor.h"

void plant_init(struct plant *pl)
{
    pl->pressure_pa = 0.0;
    pl->peak_pa = 0.0;
    pl->pump_rate_pa_s = 4000.0;
    pl->stall_pa = 150000.0;
    pl->vent_tau_s = 0.15;
    pl->leak_tau_s = 0.0;
    pl->sensor_override = -1;
}

void plant_step(struct plant *pl, double dt_s, double duty, int vent)
{
    double p = pl->pressure_pa;
    double dp = duty * pl->pump_rate_pa_s * (1.0 - p / pl->stall_pa);
    if (vent)
        dp -= p / pl->vent_tau_s;
    else if (pl->leak_tau_s > 0.0)
        dp -= p / pl->leak_tau_s;
    p += dp * dt_s;
    pl->pressure_pa = p < 0.0 ? 0.0 : p;
    if (pl->pressure_pa > pl->peak_pa)
        pl->peak_pa = pl->pressure_pa;
}

static double ratio(const struct plant *pl)
{
    double r = SENSOR_OFFSET_RATIO + SENSOR_RATIO_PER_PA * pl->pressure_pa;
    return r > 1.0 ? 1.0 : r;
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
