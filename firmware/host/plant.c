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
/* The body of scene "flat" at L2 (worm_sim/tiers/dynamic.py): each extreme 0.05 kg (robot
 * and payload) on 0.4905 N of normal load; the stack's spring k = A / c and damper. */
#define STACK_STIFFNESS_N_M (BELLOWS_AREA_M2 / STACK_COMPLIANCE_M_PER_PA)
#define STACK_DAMPING_N_S_M 2.0
#define EXTREME_MASS_KG 0.05
#define EXTREME_NORMAL_N (EXTREME_MASS_KG * 9.81)
#define PAD_MU_STATIC 0.9 /* TPU pads (worm_sim/effects/friction.py) */
#define PAD_MU_KINETIC 0.8
#define CASING_MU_STATIC 0.15 /* PLA casings */
#define CASING_MU_KINETIC 0.125
#define CHAMBER_SUBSTEPS 10 /* steps per plant step: 0.1 ms at the 1 ms tick */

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
    pl->front_x_m = pl->rear_x_m = pl->front_v_m_s = pl->rear_v_m_s = 0.0;
    pl->direction = 0;
    pl->front_anchor = 1;
    pl->rear_anchor = 0;
    pl->front_stuck = pl->rear_stuck = 1;
}

void plant_set_leak_tau(struct plant *pl, double tau_s)
{
    pl->leak_tau_s = tau_s;
    /* sealed, at rest: (V0 + (p + pa) A c) dp/dt = -pa g p, so tau = capacity / (pa g) */
    double capacity = pl->volume_m3 + ATMOSPHERE_PA * BELLOWS_AREA_M2 * STACK_COMPLIANCE_M_PER_PA;
    pl->leak_m3_s_pa = tau_s > 0.0 ? capacity / (ATMOSPHERE_PA * tau_s) : 0.0;
}

static double sign(double x) { return x > 0.0 ? 1.0 : x < 0.0 ? -1.0 : 0.0; }

/* Free-air flow into the chamber [m^3/s] at gauge p: pump (check valve), vent, leak. */
static double chamber_flow(const struct plant *pl, double p, double duty, int vent)
{
    double pump = duty * pl->flow_m3_s * (1.0 - p / pl->stall_pa);
    double area = 0.25 * PI * pl->orifice_m * pl->orifice_m;
    double valve = vent ? ORIFICE_CD * area * sqrt(2.0 * fabs(p) / AIR_DENSITY_KG_M3) : 0.0;
    return (pump > 0.0 ? pump : 0.0) - (p < 0.0 ? -valve : valve) - pl->leak_m3_s_pa * p;
}

/* One step of h of the chamber and the body, as the twin's L2 tier takes it
 * (worm_sim/tiers/dynamic.py, DynamicTier._trial) at a fixed step: the pressure with the
 * volume held at the step's start (here explicit in the flows), coupled to the motion through
 * the sealed air's stiffness beta = (p + pa) dV/de / V, so the end pressure is
 * p_pred - beta h (e1 - e0) / h; the stack's spring and damper implicit; velocity-level
 * Coulomb friction of each extreme (it sticks when the force that holds it within the step,
 * momentum included, is within its static limit, or its kinetic one while it slides), the
 * pad on the ground by the phase: pumping engages the rear pad, venting the front one. */
static void chamber_step(struct plant *pl, double h, double duty, int vent)
{
    if (vent)
        pl->direction = -1;
    else if (duty > 0.0)
        pl->direction = 1;
    int front_pad = pl->direction <= 0, rear_pad = !front_pad;
    double sf = EXTREME_NORMAL_N * (front_pad ? PAD_MU_STATIC : CASING_MU_STATIC);
    double kf = EXTREME_NORMAL_N * (front_pad ? PAD_MU_KINETIC : CASING_MU_KINETIC);
    double sr = EXTREME_NORMAL_N * (rear_pad ? PAD_MU_STATIC : CASING_MU_STATIC);
    double kr = EXTREME_NORMAL_N * (rear_pad ? PAD_MU_KINETIC : CASING_MU_KINETIC);
    double k = STACK_STIFFNESS_N_M, p0 = pl->pressure_pa;
    double e = pl->front_x_m - pl->rear_x_m;
    double volume = pl->volume_m3 + BELLOWS_AREA_M2 * e, dv_de = BELLOWS_AREA_M2;
    if (volume < 0.1 * pl->volume_m3) /* convolutions closed: no air volume change */
        volume = 0.1 * pl->volume_m3, dv_de = 0.0;
    double beta = (p0 + ATMOSPHERE_PA) * dv_de / volume;
    double p_pred = p0 + h * ATMOSPHERE_PA * chamber_flow(pl, p0, duty, vent) / volume;
    double cap_f = pl->front_stuck || front_pad != pl->front_anchor ? sf : kf;
    double cap_r = pl->rear_stuck || rear_pad != pl->rear_anchor ? sr : kr;
    double f_star = k * (STACK_COMPLIANCE_M_PER_PA * p_pred - e);
    double stiff = h * k * (1.0 + STACK_COMPLIANCE_M_PER_PA * beta) + STACK_DAMPING_N_S_M;
    double af = EXTREME_MASS_KG / h, ar = af;
    double bf = af * pl->front_v_m_s + f_star, br = ar * pl->rear_v_m_s - f_star;
    double vf = 0.0, vr = 0.0;
    if (fabs(bf) > cap_f || fabs(br) > cap_r) {
        double vf_slide = (bf - kf * sign(bf)) / (af + stiff);
        double vr_slide = (br - kr * sign(br)) / (ar + stiff);
        if (fabs(bf) > cap_f && fabs(br + stiff * vf_slide) <= cap_r) {
            vf = vf_slide; /* front slides, rear sticks */
        } else if (fabs(br) > cap_r && fabs(bf + stiff * vr_slide) <= cap_f) {
            vr = vr_slide; /* rear slides, front sticks */
        } else { /* both slide */
            double rhs_f = bf - kf * sign(bf + stiff * vr_slide);
            double rhs_r = br - kr * sign(br + stiff * vf_slide);
            double det = af * ar + stiff * (af + ar);
            vf = ((ar + stiff) * rhs_f + stiff * rhs_r) / det;
            vr = (stiff * rhs_f + (af + stiff) * rhs_r) / det;
        }
    }
    double p = p_pred - beta * h * (vf - vr);
    pl->front_v_m_s = vf;
    pl->rear_v_m_s = vr;
    pl->front_x_m += h * vf;
    pl->rear_x_m += h * vr;
    pl->front_anchor = front_pad;
    pl->rear_anchor = rear_pad;
    pl->front_stuck = vf == 0.0;
    pl->rear_stuck = vr == 0.0;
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
        for (int i = 0; i < CHAMBER_SUBSTEPS; i++)
            chamber_step(pl, dt_s / CHAMBER_SUBSTEPS, duty, vent);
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
